# pantry merge shards=[datasets/big_shards/0,datasets/big_shards/1] out=datasets/big
defaults:
  - merge_schema
  - hydra: pantry
  - _self_

shards: [datasets/big_shards/0, datasets/big_shards/1]
out: datasets/big
overwrite: false
