# @package _global_
# Beyond the paper (its section 5: "train different types of GNNs ... especially in the
# generalization to more objects"): the paper's GNN with sum aggregation (the paper) and with
# mean aggregation, and the relational network (conf/model/relational.yaml), 10 seeds each,
# trained on the paper's 5-object set and scored zero-shot on 1000 fresh states per count 1..15.
#   pantry generate                                                        (datasets/n5_s0)
#   pantry train -m experiment=beyond_models                               (gnn: add, mean)
#   pantry train -m experiment=beyond_models model=relational model.aggr=max
#   pantry report sweep=runs/beyond_models
# Two commands because Hydra's basic sweeper takes products, not pairs: gnn x max is no model.
# The command line replaces the sweep's model.aggr. The report groups runs by model name, so
# its gnn rows pool both aggregations; the run folders (and results.parquet's run column) keep
# them apart.
defaults:
  - override /model: gnn
hydra:
  sweeper:
    params:
      model.aggr: add,mean
      seed: range(10)
data: datasets/n5_s0
epochs: 100
out: runs/beyond_models/${model.name}_${model.aggr}_s${seed}
evaluate:
  n_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
  n_graphs: 1000
  seed: 1000
