"""igate.control"""
