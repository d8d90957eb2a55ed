# A transformer over the objects (pantry/model/attention.py): 3 pre-norm encoder layers, 4 heads,
# the pairs' relative geometry as a per-head attention bias and a value offset, no positional
# encoding of the object index; box sizes as features.
name: attention
hidden: 64
layers: 3
heads: 4
include_sizes: true
