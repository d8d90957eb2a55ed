# The relational network extended (pantry/model/relational.py): three rounds, the max and the
# mean over the other objects concatenated (some neighbour does X / what share do), box sizes as
# features, residual node updates and a LayerNorm per round. Trained on scenes of mixed object
# counts (experiment=beyond_generalise) it is the best model of profile=beyond.
name: relational
hidden: 64
layers: 3
aggr: max+mean
include_sizes: true
residual: true
norm: true
