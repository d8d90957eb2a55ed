# @package hydra
# Stages write only to their `out` folder: no Hydra run folders, no chdir, no log files.
run:
  dir: .
sweep:
  # Each sweep's multirun.yaml in a folder of its own beside its runs: a later sweep into the
  # same folder keeps the earlier record (sweeps/<date>-<time>-<pid>/multirun.yaml).
  dir: ${parent:${out}}/sweeps/${sweep_id:}
  subdir: .
output_subdir: null
job:
  chdir: false
defaults:
  - override job_logging: none
  - override hydra_logging: none
