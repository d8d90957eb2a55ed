# A Ray cluster of machines you already have, for `ray up deploy/ray-cluster.yaml`
# (docs/scaling.md, "On a real cluster"). Not tested here: this machine has no second one.
# Every node needs the same checkout at the same path and a shared file system for the
# datasets and runs (pantry's tasks write into the driver's folder).
cluster_name: pantry
provider:
  type: local
  head_ip: 10.0.0.1                    # your head node
  worker_ips: [10.0.0.2, 10.0.0.3]     # your workers
auth:
  ssh_user: pantry
  ssh_private_key: ~/.ssh/id_ed25519
min_workers: 2
max_workers: 2
# The checkout lives on the shared file system (e.g. NFS at /shared/pantry), so no file mounts.
setup_commands:
  - cd /shared/pantry && make setup    # the venv, with the ray extra
head_start_ray_commands:
  - ray stop
  - RAY_USAGE_STATS_ENABLED=0 /shared/pantry/.venv/bin/ray start --head --port=6379 --include-dashboard=false
worker_start_ray_commands:
  - ray stop
  - RAY_USAGE_STATS_ENABLED=0 /shared/pantry/.venv/bin/ray start --address=$RAY_HEAD_IP:6379
