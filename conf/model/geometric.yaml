# Message passing over nearby boxes with the world's box relations on the edges
# (pantry/model/geometric.py): per ordered pair and per pair of boxes (now / at goal) the
# overlaps, intersection, hemmed-in sides, rests-on and carries; messages only between
# boxes within twice the gripper clearance; the max over them (max+add: 97.9 % instead of
# 99.5 % at n = 100 from 10k states); 4 residual rounds with LayerNorm, then Linear(64->3).
# Needs the sizes (the boxes) as features.
name: geometric
hidden: 64
layers: 4
aggr: max
include_sizes: true
clearance: 0.03  # the training world's gripper_clearance (table, table_large; world=sim: 0.05): pantry train refuses another, pantry reproduce takes its world's
