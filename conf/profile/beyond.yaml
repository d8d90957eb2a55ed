# @package _global_
# Beyond the paper (issue 9): models trained on scenes of every count 1..10 on the growing table
# (world=table_large), scored on fresh states of 1..15, 20, 30, 50 and 100 objects, and run in
# the closed loop at 5..50 objects. `pantry reproduce profile=beyond`. Sized for 30 min on 2 free
# cores, not yet timed end to end (a relational_plus epoch on 2.8k states took 25 s on a loaded
# machine, the gnn's 1.7 s): lower seeds, epochs or train_graphs if it runs longer.
defaults:
  - override /world: table_large
out: runs/beyond
data_root: datasets/beyond
train_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
train_graphs: 1000  # per count: 10 000 states
eval_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 20, 30, 50, 100]
eval_graphs: 300
models: [gnn, relational_plus, attention]
seeds: 3
epochs: 20
batch_size: 64
lr: 0.003
split: episode
train_options:
  lr_schedule: cosine
rollout_model: relational_plus
rollout_policies: [expert, model, masked, verified]
rollout_objects: [5, 15, 30, 50]
rollout_episodes: 100
optimal_objects: [2, 3, 4, 5, 6]
strategy_objects: [5, 15, 30]
optimal_scenes: 20
