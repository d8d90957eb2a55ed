# @package hydra.launcher
# `hydra/launcher=slurm`: each sweep job a SLURM job (docs/scaling.md, "On SLURM"), as
# `submitit_slurm` with pantry's sizes; override per sweep, e.g. hydra.launcher.partition=gpu.
# The jobs write into the sweep's `out` folders, so the nodes must share this file system.
defaults:
  - submitit_slurm
submitit_folder: ${hydra.sweep.dir}/submitit/%j   # SLURM's logs beside the sweep's record
timeout_min: 120
cpus_per_task: 2        # a training run uses 1-2 threads; generation `workers=N` wants N
mem_gb: 8               # 2M streamed states peak at ~2.1 GB (docs/scaling.md)
tasks_per_node: 1
nodes: 1
array_parallelism: 64   # jobs of one sweep running at once
max_num_timeout: 3      # a job preempted or timed out is requeued, up to 3 times
setup:
  - export RAY_USAGE_STATS_ENABLED=0
  - export OMP_NUM_THREADS=${hydra.launcher.cpus_per_task}
