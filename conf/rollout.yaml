# pantry rollout run=runs/gnn_s0 policy=masked n_objects=15 episodes=100 out=runs/gnn_s0/rollout
defaults:
  - rollout_schema
  - policy: expert
  - world: table  # used without a run (or with world_from_run=false)
  - expert: staging
  - sim: default  # used by perception=camera / executor=arm
  - hydra: pantry
  - _self_

run: ""
n_objects: 15
episodes: 100
seed: 2000
step_budget_factor: 3
out: ${rollout_root:${run}}/rollout_${policy.name}_n${n_objects}
log: true
log_start: now      # log time of step 0: now (recorded in the log's config), ns since 1970, or ISO 8601
log_step_seconds: 1.0
scene_text: false   # a text label over each object in the Foxglove scene (class, expert, probabilities)
progress: auto     # a bar on a terminal, plain lines in a log; true | false
threads: 1
world_from_run: true
perception: truth  # truth | camera
executor: teleport  # teleport | arm
