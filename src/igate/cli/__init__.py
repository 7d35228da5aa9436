"""igate.cli"""
