# The masked ranking with the world as its check and a memory of the episode
# (pantry/rollout/verified.py): no move back to a state already visited, objects at their goal
# stay, and no object is parked twice, so greedy loops end.
name: verified
