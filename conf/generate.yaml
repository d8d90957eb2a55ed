# pantry generate n_objects=5 n_graphs=1000 seed=0 out=datasets/n5_s0
defaults:
  - generate_schema
  - world: table
  - expert: staging
  - hydra: pantry
  - _self_

n_objects: 5
n_graphs: 1000
seed: 0
out: datasets/n${n_objects}_s${seed}
overwrite: false
progress: auto     # a bar on a terminal, plain lines in a log; true | false
