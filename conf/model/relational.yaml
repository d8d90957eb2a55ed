# Message passing on pairwise relative geometry (pantry/model/relational.py): per ordered pair an
# edge MLP on [h_i, h_j, p_j-p_i, g_j-p_i, p_j-g_i, g_j-g_i], the max over the other objects, a
# node MLP on [h_i, message]; 2 rounds, then Linear(64->3). 40 067 parameters (the GNN: 5 853).
# The defaults, measured on datasets/n5_s0, 100 epochs, seeds 0-2 (test split / fresh 5 / fresh
# 15-object states, 1000 each):
#   hidden 32 / 64 / 128:        89.1 / 84.3 / 76.0 %, 92.5 / 88.6 / 79.3 %, 94.0 / 89.3 / 80.3 %
#   aggr mean (hidden 64):       91.0 / 86.2 / 72.8 %; max keeps "some j blocks i" sharp as n grows
#   include_sizes=true:          94.0 / 88.7 / 79.7 %: no clear gain, so the paper's 6 features
#   layers 3:                    94.6 / 90.4 / 81.8 % (10 seeds: 94.5 / 89.7 / 80.6 %), 1.5x the time
# hidden 64 and 2 rounds: most of the gain at about 14 s per run on one core (hidden 128: 27 s).
name: relational
hidden: 64
layers: 2
aggr: max
include_sizes: false
