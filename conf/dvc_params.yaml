# The root config DVC composes into params.yaml before every `dvc exp run` (.dvc/config's
# [hydra] section): `dvc exp run -S profile=smoke` picks conf/profile/smoke.yaml, the file
# `pantry reproduce profile=smoke` reads, and dvc.yaml's stages follow it. Not a stage.
defaults:
  - profile: paper
  - _self_
