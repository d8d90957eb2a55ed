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
