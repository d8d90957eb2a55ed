# Learns the box relations from raw geometry (pantry/model/learned.py): per object its pose,
# goal and size and the world's constants (work area, staging strip, min_gap, clearance) as
# inputs, lengths in units of the clearance; per pair the 24 corner-to-corner offsets of the
# boxes now and at the goal; no predicate of the world's. Pairs within `reach` clearances pass
# messages, max-pooled; residual rounds with LayerNorm, then Linear(64->3).
name: learned
hidden: 64
layers: 4
aggr: max
include_sizes: true
reach: 2.0
# Where the inputs saturate, in clearances: edge distances at 2 (an object in the middle of a
# 2.5 m table then looks like one in the middle of the 0.8 m training table), corner offsets in
# [-15, 3] (beyond the largest sum of two catalog sizes; beyond the reach). The first design's
# 10 and [-20, 20] scored 88.7 % at n = 100 from 45k states, these 97.9 % (same 8 epochs).
edge_clip: 2.0
pair_low: -15.0
pair_high: 3.0
