"""placeholder until the split lands"""
