# pantry train model=gnn data=datasets/n5_s0 seed=0 epochs=100 out=runs/gnn_s0
defaults:
  - train_schema
  - model: gnn
  - hydra: pantry
  - _self_
  - experiment: null  # conf/experiment/*: the paper's studies as sweep overlays

data: datasets/n5_s0
seed: 0
epochs: 100
batch_size: 32
lr: 3.0e-3
split: episode  # the paper shuffles states (split=graph), which leaks between train and test
out: runs/${model.name}_s${seed}
resume: false
rerun: "off"
progress: auto     # a bar on a terminal, plain lines in a log; true | false
evaluate:  # zero-shot evaluation into OUT/eval after training (e.g. evaluate.n_objects=[1,5,15])
  n_objects: []
  n_graphs: 1000
  seed: 1000
  data_root: datasets/eval
