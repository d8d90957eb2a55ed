# @package _global_
# model=learned trained to serve many worlds (issue 21; docs/models.md, "One model for many
# worlds"): 200k states of 1-10 objects, each count's 20k split over 8 worlds, two of them
# table_large itself and six drawn around it by pantry.dataset.varied (clearance 0.015-0.1 m
# log-uniform, min_gap 3-30 mm, the table 0.85-1.35x, stacks of 2-4, p_stack 0.2-0.5; none of
# profile=beyond's unseen worlds), and an intermediate label's loss aimed at p = 0.9 so that a
# confident target outranks a parking in the masked policy (the expert's order).
#   .venv/bin/python scripts/varied_data.py datasets/learned_worlds 20000 8 2
#   pantry train experiment=learned_worlds
# The first dataset is table_large's own (n1_w0): a run's world, for rollouts, is its first's.
defaults:
  - override /model: learned
# 6 epochs: what was measured (297 s CPU at load 12-18; docs/models.md); the base-world
# headline's 14 epochs were not run on these data (the machine's load left no time for it)
epochs: 6
batch_size: 128
lr: 0.003
lr_schedule: cosine
train_fraction: 0.9
test_fraction: 0.05
intermediate_smoothing: 0.1
out: runs/learned_worlds_s${seed}
data:
  - datasets/learned_worlds/n1_w0
  - datasets/learned_worlds/n1_w1
  - datasets/learned_worlds/n1_w2
  - datasets/learned_worlds/n1_w3
  - datasets/learned_worlds/n1_w4
  - datasets/learned_worlds/n1_w5
  - datasets/learned_worlds/n1_w6
  - datasets/learned_worlds/n1_w7
  - datasets/learned_worlds/n2_w0
  - datasets/learned_worlds/n2_w1
  - datasets/learned_worlds/n2_w2
  - datasets/learned_worlds/n2_w3
  - datasets/learned_worlds/n2_w4
  - datasets/learned_worlds/n2_w5
  - datasets/learned_worlds/n2_w6
  - datasets/learned_worlds/n2_w7
  - datasets/learned_worlds/n3_w0
  - datasets/learned_worlds/n3_w1
  - datasets/learned_worlds/n3_w2
  - datasets/learned_worlds/n3_w3
  - datasets/learned_worlds/n3_w4
  - datasets/learned_worlds/n3_w5
  - datasets/learned_worlds/n3_w6
  - datasets/learned_worlds/n3_w7
  - datasets/learned_worlds/n4_w0
  - datasets/learned_worlds/n4_w1
  - datasets/learned_worlds/n4_w2
  - datasets/learned_worlds/n4_w3
  - datasets/learned_worlds/n4_w4
  - datasets/learned_worlds/n4_w5
  - datasets/learned_worlds/n4_w6
  - datasets/learned_worlds/n4_w7
  - datasets/learned_worlds/n5_w0
  - datasets/learned_worlds/n5_w1
  - datasets/learned_worlds/n5_w2
  - datasets/learned_worlds/n5_w3
  - datasets/learned_worlds/n5_w4
  - datasets/learned_worlds/n5_w5
  - datasets/learned_worlds/n5_w6
  - datasets/learned_worlds/n5_w7
  - datasets/learned_worlds/n6_w0
  - datasets/learned_worlds/n6_w1
  - datasets/learned_worlds/n6_w2
  - datasets/learned_worlds/n6_w3
  - datasets/learned_worlds/n6_w4
  - datasets/learned_worlds/n6_w5
  - datasets/learned_worlds/n6_w6
  - datasets/learned_worlds/n6_w7
  - datasets/learned_worlds/n7_w0
  - datasets/learned_worlds/n7_w1
  - datasets/learned_worlds/n7_w2
  - datasets/learned_worlds/n7_w3
  - datasets/learned_worlds/n7_w4
  - datasets/learned_worlds/n7_w5
  - datasets/learned_worlds/n7_w6
  - datasets/learned_worlds/n7_w7
  - datasets/learned_worlds/n8_w0
  - datasets/learned_worlds/n8_w1
  - datasets/learned_worlds/n8_w2
  - datasets/learned_worlds/n8_w3
  - datasets/learned_worlds/n8_w4
  - datasets/learned_worlds/n8_w5
  - datasets/learned_worlds/n8_w6
  - datasets/learned_worlds/n8_w7
  - datasets/learned_worlds/n9_w0
  - datasets/learned_worlds/n9_w1
  - datasets/learned_worlds/n9_w2
  - datasets/learned_worlds/n9_w3
  - datasets/learned_worlds/n9_w4
  - datasets/learned_worlds/n9_w5
  - datasets/learned_worlds/n9_w6
  - datasets/learned_worlds/n9_w7
  - datasets/learned_worlds/n10_w0
  - datasets/learned_worlds/n10_w1
  - datasets/learned_worlds/n10_w2
  - datasets/learned_worlds/n10_w3
  - datasets/learned_worlds/n10_w4
  - datasets/learned_worlds/n10_w5
  - datasets/learned_worlds/n10_w6
  - datasets/learned_worlds/n10_w7
