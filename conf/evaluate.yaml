# pantry evaluate run=runs/gnn_s0 n_objects=[1,2,...,15] out=runs/gnn_s0/eval
defaults:
  - evaluate_schema
  - hydra: pantry
  - _self_

run: runs/gnn_s0
n_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
n_graphs: 1000
seed: 1000
data: []
data_root: datasets/eval
out: ${run}/eval
progress: true
