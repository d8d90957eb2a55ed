# @package _global_
# Beyond the paper (issue 9): models trained on scenes of every count 1..10 on the growing table
# (world=table_large), scored on fresh states of 1..20, 30, 50 and 100 objects, run in the
# closed loop at 5..100 objects, a learning curve, plans against the shortest (n <= 6).
# `pantry reproduce profile=beyond`; sized for 30 min on this 2-core machine (README: the wall
# time per stage). Its accuracy part alone (no rollouts) took 33.7 min at a load average of 8-10
# (train 9 runs 21 min, evaluate 5.3, learning curve 6.9); before, with attention and 40k
# states, training alone took 42 min under the same load.
defaults:
  - override /world: table_large
out: runs/beyond
data_root: datasets/beyond
train_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
train_graphs: 2000  # per count: 20 000 states, 14 000 of them in each seed's training split
eval_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 30, 50, 100]  # every count issue 21 sets a goal at
eval_graphs: 300
# geometric is the best model (README: the per-model sweep); attention is left out here: 78 s
# per epoch on 28k states, below relational_plus, it alone took most of the 30 minutes
# learned: the network that finds the relations from raw geometry (pantry/model/learned.py),
# trained as issue 21's goals say (model_runs below: 200k states, not the others' 20k)
models: [gnn, relational_plus, geometric, learned]
seeds: 3
epochs: 10
batch_size: 128
lr: 0.003
split: episode
train_options:
  lr_schedule: cosine
  # the last epoch, where the cosine schedule ends: geometric's validation accuracy is 100 %
  # from epoch 1 or 2 on, and best_val keeps that tie's first epoch, which extrapolates worse
  # (99.0 against 99.5 % at n = 100 from 10k states)
  select: last
# model=learned at issue 21's size, as conf/experiment/learned_worlds.yaml trains it (docs/models.md):
# 20 000 states per count (200k, 180k of them in the training split), each count's split over 8
# worlds, 2 of them table_large itself and 6 drawn around it (pantry.dataset.varied: none of the
# unseen worlds below), an intermediate label's loss aimed at p = 0.9; 6 epochs, one seed
model_runs:
  learned:
    train_graphs: 20000
    epochs: 6
    seeds: 1
    worlds_per_count: 8
    base_share: 2
    train_options: {train_fraction: 0.9, test_fraction: 0.05, intermediate_smoothing: 0.1}
    curve_graphs: [100, 1000]  # 1k and 10k states (24 epochs each); with the main run: 200k
# and in the closed loop at issue 21's episode counts (the expert solves each count's scenes once
# for both models): masked is the issue's policy, ordered the same ranking in the expert's order
model_rollouts:
  - {model: learned, policies: [masked], objects: [15, 50, 100], episodes: [500, 200, 200]}
  - {model: learned, policies: [ordered], objects: [15, 50, 100], episodes: [500, 200, 50]}
rollout_model: geometric  # the best model (README: the per-model sweep); its sparse planning form runs 100 objects at ~30 ms a step
rollout_policies: [model, masked, ordered, verified, lookahead]  # the expert's own steps are every rollout's yardstick
rollout_objects: [5, 15, 30, 50, 100]
rollout_episodes: [200, 200, 60, 20, 6]  # what fits beside the rest; the issue's counts (1000 at 15, 200 elsewhere): scripts/closed_loop.py (README)
optimal_objects: [2, 3, 4, 5, 6]
strategy_objects: [5, 15, 30]
optimal_scenes: 20
curve_models: [gnn, geometric, learned]
curve_graphs: [100, 300, 1000]  # per count: 1k, 3k, 10k states; the main runs are the 20k point
curve_objects: [5, 15, 30]
# The rule-based reference beside the networks (pantry.evaluate.reference): a CART tree of depth
# 8 over geometric's inputs, fitted on seed 0's training split (about 2 s), scored on the same
# fresh states and on the worlds below.
reference_depth: 8
# Worlds none of the models was trained in, each differing from table_large in one respect
# (pantry.reproduce.worlds; README: how much each changes the expert's labels, measured): every
# model's seed 0, not retrained, scored on 200 fresh states of 10 objects and rolled out
# (policy=masked) for 20 episodes there, beside the training world itself.
world_objects: 10
world_graphs: 200
world_episodes: 20
world_variants:
  table_0.6x0.45: {width: 0.6, depth: 0.45}  # a smaller work area: more crowded
  table_1.2x0.9: {width: 1.2, depth: 0.9}  # a larger one: 9 % of its objects relabelled under the training table
  levels_5: {max_levels: 5, p_stack: 0.6}  # stacks up to 5 high (training: 3)
  cubes: {catalog: cubes}  # conf/world/objects/cubes.yaml instead of the YCB boxes
  ycb_x1.3: {size_scale: 1.3}  # every YCB box 1.3x larger in each axis
  min_gap_0: {min_gap: 0.0}  # table poses may touch (training: 1 cm apart)
  clearance_0.06: {gripper_clearance: 0.06}  # twice the clearance: geometric and the tree refuse it

