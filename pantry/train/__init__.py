"""pantry.train"""
