# @package _global_
# The paper's figure 6: GNN vs NN vs the input-free baseline, 10 seeds, test accuracy per epoch.
#   pantry generate            (the training set: datasets/n5_s0)
#   pantry train -m experiment=paper_fig6
#   pantry report sweep=runs/paper_fig6
hydra:
  sweeper:
    params:
      model: gnn,mlp,baseline
      seed: range(10)
data: datasets/n5_s0
epochs: 100
lr: 3.0e-3
out: runs/paper_fig6/${model.name}_s${seed}
