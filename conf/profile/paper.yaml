# @package _global_
# The paper's protocol (section 4.1): 1000 training states of 5 objects, 3 models x 10 seeds,
# 100 epochs, zero-shot on 1000 fresh states for every object count 1..15, and closed-loop
# rollouts of the first GNN run.
#
# One protocol: `pantry reproduce profile=paper` reads this file through Hydra, and dvc.yaml
# loads the same file through `vars` (its stages' `params` point here), so the two never
# disagree. Every key dvc.yaml uses must be in this file (DVC sees no schema defaults).
out: runs/paper
data_root: datasets
train_objects: 5
train_graphs: 1000
train_seed: 0
eval_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
eval_graphs: 1000
eval_seed: 1000
models: [gnn, mlp, baseline]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
epochs: 100
batch_size: 32
lr: 0.003
# The paper's split by state: it leaks (states of one episode on both sides); REPORT.md shows
# the accuracy on fresh states beside it.
split: graph
rollout_model: gnn
rollout_policies: [expert, model, masked, random]
rollout_objects: [5, 15]
rollout_episodes: 100
rollout_seed: 2000
# A checkpoint at the end of each run only (not every 10 epochs): a run trains in seconds, and
# each intermediate checkpoint costs every seed of a stack a file write with fsync (about 20 ms
# of wall time). Not a content key: the runs train to the same numbers either way.
train_options:
  checkpoint_every: 100
