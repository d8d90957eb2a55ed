# @package _global_
# The loop in the simulator (docs/sim.md): a gnn trained as the paper does (one seed), then the
# expert and its masked policy on the rail-mounted Panda with truth, noise-free and noisy camera
# perception at 5 and 15 objects on world=sim. A few minutes on 2 cores.
#   pantry reproduce profile=sim out=runs/sim
defaults:
  - /world@sim_world: sim
out: runs/sim
data_root: ${out}/datasets
train_objects: 5
train_graphs: 1000
train_seed: 0
eval_objects: [5, 15]
eval_graphs: 200
eval_seed: 1000
models: [gnn]
seeds: [0]
epochs: 20
batch_size: 32
lr: 0.003
split: episode
jobs: 2
rollout_model: gnn
rollout_policies: []
rollout_objects: [5]
rollout_episodes: 1
rollout_seed: 2000
sim_objects: [5, 15]
sim_policies: [expert, masked]
sim_episodes: 10
sim_depth_noise: 0.005
sim_dropout: 0.05
