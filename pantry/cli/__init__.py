"""pantry.cli"""
