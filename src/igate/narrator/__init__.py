"""igate.narrator"""
