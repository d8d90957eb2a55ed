# @package hydra
# Stages write only to their `out` folder: no Hydra run folders, no chdir, no log files.
run:
  dir: .
sweep:
  dir: ${parent:${out}}  # multirun.yaml lands beside the runs of the sweep
  subdir: .
output_subdir: null
job:
  chdir: false
defaults:
  - override job_logging: none
  - override hydra_logging: none
