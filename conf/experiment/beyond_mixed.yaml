# @package _global_
# The paper's future work (section 5): "the datasets could be populated by scenes with multiple
# numbers of objects". The models of experiment=beyond_models, trained instead on 334 states each
# of 3, 5 and 8 objects (about the paper's 1000 states in all), 10 seeds, scored zero-shot on
# 1000 fresh states per count 1..15; compare with runs/beyond_models (5 objects only).
#   pantry generate -m n_objects=3,5,8 n_graphs=334 'out=datasets/mixed/n${n_objects}_g334_s0'
#   pantry train -m experiment=beyond_mixed                               (gnn: add, mean)
#   pantry train -m experiment=beyond_mixed model=relational model.aggr=max
#   pantry report sweep=runs/beyond_mixed
# As in beyond_models: two commands (a product sweep has no gnn x max), and the report's gnn
# rows pool both aggregations; the run folders keep them apart.
defaults:
  - override /model: gnn
hydra:
  sweeper:
    params:
      model.aggr: add,mean
      seed: range(10)
data: [datasets/mixed/n3_g334_s0, datasets/mixed/n5_g334_s0, datasets/mixed/n8_g334_s0]
epochs: 100
out: runs/beyond_mixed/${model.name}_${model.aggr}_s${seed}
evaluate:
  n_objects: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
  n_graphs: 1000
  seed: 1000
