"""igate.analysis"""
