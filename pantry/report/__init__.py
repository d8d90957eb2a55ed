"""pantry.report"""
