"""igate.drone"""
