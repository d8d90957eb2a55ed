# The masked policy in the expert's order (pantry/rollout/policies.py, ordered_moves): a legal
# move to the goal that the model gives at least 0.2 probability of `target` goes before any
# parking, as the expert parks only when no object can go to its goal.
name: ordered
