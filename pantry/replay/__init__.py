"""pantry.replay"""
