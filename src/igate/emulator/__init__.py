"""igate.emulator"""
