# pantry evaluate run=runs/gnn_s0 n_objects=[1,2,...,15] out=runs/gnn_s0/eval
# pantry evaluate run=runs/mlp_s0 split=test split_run=runs/gnn_s0 out=runs/mlp_s0/on_gnn_test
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
split: ""        # train|test|val: score on split_run's split.parquet states, not fresh datasets
split_run: ${run}
out: ${run}/eval
progress: auto     # a bar on a terminal, plain lines in a log; true | false
