# pantry reproduce profile=paper out=runs/paper       (profile=smoke: the same protocol, tiny)
defaults:
  - reproduce_schema
  - world: table
  - expert: staging
  - hydra: pantry
  - _self_
  - profile: paper

progress: true
jobs: 2
