"""pantry.rollout"""
