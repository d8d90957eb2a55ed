# @package _global_
# The loop in the simulator (docs/sim.md): the project's best model, geometric (README: the
# per-model sweep), trained on mixed counts 1..10 of the simulated world itself (world=sim: its
# clearance and stacking rules are the arm's), scored on fresh states of 5 and 15 objects, then
# the expert and geometric's masked policy on the rail-mounted Panda with truth, noise-free and
# noisy camera perception at 5 and 15 objects. 7.4 min on 2 shared cores at load 0.3-4.4
# (train 46 s, simulate 396 s), 12.5 min at load 4.6-7.6: docs/sim.md.
#   pantry reproduce profile=sim out=runs/sim
defaults:
  - /world@sim_world: sim
  - override /world: sim
out: runs/sim
data_root: ${out}/datasets
train_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
train_graphs: 300  # per count: 3000 states, 2100 of them in the training split
train_seed: 0
eval_objects: [5, 15]
eval_graphs: 200
eval_seed: 1000
models: [geometric]
seeds: [0]
epochs: 10
batch_size: 32
lr: 0.003
split: episode
train_options:
  lr_schedule: cosine
  select: last  # as profile=beyond: the cosine schedule's last epoch
jobs: 2
rollout_model: geometric
rollout_policies: []
rollout_objects: [5]
rollout_episodes: 1
rollout_seed: 2000
sim_objects: [5, 15]
sim_policies: [expert, masked]
sim_episodes: 10
sim_depth_noise: 0.005
sim_dropout: 0.05
