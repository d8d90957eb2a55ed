"""pantry.model"""
