# @package _global_
# The same protocol and code paths on tiny sizes: a few seconds, for tests and CI.
out: runs/smoke
data_root: ${out}/datasets
train_objects: 5
train_graphs: 120
eval_objects: [1, 3, 5, 6]
eval_graphs: 40
models: [gnn, mlp, baseline]
seeds: 2
epochs: 3
jobs: 1
rollout_policies: [expert, masked]
rollout_objects: [5]
rollout_episodes: 3
split: graph
