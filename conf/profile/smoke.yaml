# @package _global_
# The same protocol and code paths on tiny sizes: a few seconds, for tests and CI.
# (Complete like paper.yaml, so that dvc.yaml can load it through `vars` as well.)
out: runs/smoke
data_root: ${out}/datasets
train_objects: 5
train_graphs: 120
train_seed: 0
eval_objects: [1, 3, 5, 6]
eval_graphs: 40
eval_seed: 1000
models: [gnn, mlp, baseline]
seeds: [0, 1]
epochs: 3
batch_size: 32
lr: 0.003
split: graph
jobs: 1
rollout_model: gnn
rollout_policies: [expert, masked]
rollout_objects: [5]
rollout_episodes: 3
rollout_seed: 2000
