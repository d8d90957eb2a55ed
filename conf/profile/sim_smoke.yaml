# @package _global_
# profile=sim on tiny sizes, for CI: the same code paths (geometric trained on world=sim's
# mixed counts, its masked policy on the arm) in well under a minute.
defaults:
  - /world@sim_world: sim
  - override /world: sim
out: runs/sim_smoke
data_root: ${out}/datasets
train_objects: [2, 3]
train_graphs: 20
train_seed: 0
eval_objects: [3]
eval_graphs: 10
eval_seed: 1000
models: [geometric]
seeds: [0]
epochs: 1
batch_size: 32
lr: 0.003
split: episode
jobs: 1
rollout_model: geometric
rollout_policies: []
rollout_objects: [3]
rollout_episodes: 1
rollout_seed: 2000
sim_objects: [3]
sim_policies: [expert, masked]
sim_episodes: 1
sim_depth_noise: 0.005
sim_dropout: 0.05
