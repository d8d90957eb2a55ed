"""pantry.evaluate"""
