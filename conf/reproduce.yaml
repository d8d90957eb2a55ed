# pantry reproduce profile=paper out=runs/paper       (profile=smoke: the same protocol, tiny)
defaults:
  - reproduce_schema
  - world: table
  - expert: staging
  - hydra: pantry
  - _self_
  - profile: paper

progress: auto     # a bar on a terminal, plain lines in a log; true | false
jobs: 2
executor: local   # local (jobs processes) | ray (tasks of a Ray cluster: ray_address, ray_retries)
overwrite: false  # replace datasets and runs made with another config (each stage's overwrite=true)
