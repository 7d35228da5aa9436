"""igate.identity"""
