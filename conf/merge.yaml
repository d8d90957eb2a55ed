# pantry merge shards=[datasets/big/0,datasets/big/1] out=datasets/big
defaults:
  - merge_schema
  - hydra: pantry
  - _self_

shards: [datasets/big/0, datasets/big/1]
out: datasets/big
overwrite: false
