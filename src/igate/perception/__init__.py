"""igate.perception"""
