# @package _global_
# profile=beyond on tiny sizes, for CI: the same code paths in well under a minute.
defaults:
  - override /world: table_large
out: runs/beyond_smoke
data_root: ${out}/datasets
train_objects: [1, 3, 5]
train_graphs: 40
eval_objects: [1, 5, 12]
eval_graphs: 20
models: [gnn, relational_plus, geometric, learned]
seeds: 1
epochs: 2
batch_size: 32
split: episode
jobs: 1
train_options:
  lr_schedule: cosine
# model=learned trained otherwise than the rest, and rolled out too (profile=beyond: issue 21's sizes)
model_runs:
  learned:
    train_graphs: 60
    epochs: 3
    worlds_per_count: 2  # one of them the profile's world, one drawn around it
    base_share: 1
    train_options: {train_fraction: 0.9, test_fraction: 0.05, intermediate_smoothing: 0.1}
    curve_graphs: [10]
model_rollouts:
  - {model: learned, policies: [masked], objects: [5, 12], episodes: [3, 1]}
  - {model: learned, policies: [ordered], objects: [5], episodes: [2]}
rollout_model: geometric
rollout_policies: [expert, masked, ordered, verified, lookahead]
rollout_objects: [5, 12]
rollout_episodes: [2, 1]  # one number per rollout_objects entry
optimal_objects: [3]
strategy_objects: [5]
optimal_scenes: 2
curve_models: [gnn, geometric, learned]
curve_graphs: [10, 20]
curve_objects: [5]
reference_depth: 8
world_objects: 5
world_graphs: 10
world_episodes: 2
world_variants:
  table_1.2x0.9: {width: 1.2, depth: 0.9}
  cubes: {catalog: cubes}
  clearance_0.06: {gripper_clearance: 0.06}

