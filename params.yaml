out: runs/paper
data_root: datasets
train_objects: 5
train_graphs: 1000
train_seed: 0
eval_objects:
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
- 10
- 11
- 12
- 13
- 14
- 15
eval_graphs: 1000
eval_seed: 1000
models:
- gnn
- mlp
- baseline
seeds:
- 0
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
epochs: 100
batch_size: 32
lr: 0.003
split: graph
rollout_model: gnn
rollout_policies:
- expert
- model
- masked
- random
rollout_objects:
- 5
- 15
rollout_episodes: 100
rollout_seed: 2000
train_options:
  checkpoint_every: 100
