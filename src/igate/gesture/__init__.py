"""igate.gesture"""
