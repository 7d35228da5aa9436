"""igate.demo"""
