# @package _global_
# The paper's figure 5: the GNN trained on 5-object scenes, 10 seeds, scored zero-shot on
# 1000 fresh states for each object count 1..15.
#   pantry generate            (the training set: datasets/n5_s0)
#   pantry train -m experiment=paper_fig5
#   pantry report sweep=runs/paper_fig5
defaults:
  - override /model: gnn
hydra:
  sweeper:
    params:
      seed: range(10)
data: datasets/n5_s0
epochs: 100
out: runs/paper_fig5/${model.name}_s${seed}
evaluate:
  n_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
  n_graphs: 1000
  seed: 1000
