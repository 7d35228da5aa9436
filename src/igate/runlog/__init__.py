"""igate.runlog"""
