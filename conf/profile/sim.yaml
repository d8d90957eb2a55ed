# @package _global_
# The loop in the simulator (docs/sim.md), issue 20's rows, each judged on the settled simulator:
# the expert with the noise-free camera and with the noisy one (depth noise 0.5 %, 5 % dropout)
# at 5 and 15 objects, and the masked policy of the project's best model for world=sim at 15,
# every one on the physics arm (executor=arm, perception=camera), 100 episodes each. The model,
# geometric (given the world's predicates, computed on the belief), is trained on mixed counts
# 1..10 of the simulated world itself (world=sim: its clearance and stacking rules are the arm's)
# and scored on fresh states of 5 and 15 objects. About 4 hours of CPU (n = 15: ~30 s an episode),
# jobs=2 runs two rollouts at a time: docs/sim.md.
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
sim_episodes: 100
sim_depth_noise: 0.005
sim_dropout: 0.05
sim_rows:  # <policy>_<condition>_n<n> (sim_rows=[] runs truth, camera and camera_noisy for both policies at both counts)
  - expert_camera_n5
  - expert_camera_noisy_n5
  - expert_camera_n15
  - expert_camera_noisy_n15
  - masked_camera_n15
