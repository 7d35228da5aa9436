"""igate.runtime: the flight session and the igate fly command."""
