# The paper's protocol as a DVC pipeline: generate -> train -> evaluate -> rollout -> report.
#
# One protocol: the sizes come from the same profile file that `pantry reproduce
# profile=paper` reads (conf/profile/paper.yaml); `vars` loads it and `params` makes each
# stage depend on exactly the keys it uses, so `dvc exp run -S conf/profile/paper.yaml:epochs=50`
# and `pantry reproduce epochs=50` run the same thing. The table, catalog and expert come
# from conf/world and conf/expert, as for every `pantry` stage. To run another profile,
# point `vars` and the `params` file names at it (docs/versioning.md).
vars:
  - conf/profile/paper.yaml

stages:
  generate:
    cmd: >-
      pantry generate n_objects=${train_objects} n_graphs=${train_graphs} seed=${train_seed}
      out=datasets/dvc/train progress=false
    deps: &generate_code
      - pantry/world
      - pantry/expert
      - pantry/dataset
      - pantry/cli
      - pantry/config.py
      - pantry/keys.py
      - pantry/atomic.py
      - pantry/errors.py
      - pantry/provenance.py
      - pantry/progress.py
      - pantry/parquet.py
      - pantry/outputs.py
      - conf/generate.yaml
      - conf/world
      - conf/expert
    params:
      - conf/profile/paper.yaml:
          - train_objects
          - train_graphs
          - train_seed
    outs:
      - datasets/dvc/train

  # One stage per object count (no Hydra sweep: its multirun.yaml would land in an output).
  generate_eval:
    matrix:
      n: ${eval_objects}
    cmd: >-
      pantry generate n_objects=${item.n} n_graphs=${eval_graphs} seed=${eval_seed}
      out=datasets/dvc/eval/n${item.n} progress=false
    deps: *generate_code
    params:
      - conf/profile/paper.yaml:
          - eval_graphs
          - eval_seed
    outs:
      - datasets/dvc/eval/n${item.n}

  train:
    matrix:
      model: ${models}
      seed: ${seeds}
    cmd: >-
      pantry train model=${item.model} seed=${item.seed} epochs=${epochs} batch_size=${batch_size}
      lr=${lr} split=${split} data=datasets/dvc/train out=runs/dvc/train/${item.model}_s${item.seed}
      progress=false
    deps:
      - datasets/dvc/train
      - pantry/world
      - pantry/expert
      - pantry/dataset
      - pantry/model
      - pantry/train
      - pantry/evaluate
      - pantry/cli
      - pantry/config.py
      - pantry/keys.py
      - pantry/atomic.py
      - pantry/errors.py
      - pantry/provenance.py
      - pantry/progress.py
      - pantry/parquet.py
      - pantry/outputs.py
      - conf/train.yaml
      - conf/model
    params:
      - conf/profile/paper.yaml:
          - epochs
          - batch_size
          - lr
          - split
    outs:
      - runs/dvc/train/${item.model}_s${item.seed}/checkpoint.pt
      - runs/dvc/train/${item.model}_s${item.seed}/metrics.parquet
      - runs/dvc/train/${item.model}_s${item.seed}/config.yaml
      - runs/dvc/train/${item.model}_s${item.seed}/provenance.json
      - runs/dvc/train/${item.model}_s${item.seed}/split.parquet
      - runs/dvc/train/${item.model}_s${item.seed}/.pantry-output.json
    metrics:
      - runs/dvc/train/${item.model}_s${item.seed}/metrics.json
    plots:
      - runs/dvc/train/${item.model}_s${item.seed}/accuracy_per_epoch.csv:
          x: epoch
          y: test_accuracy  # the file also holds train_ and val_accuracy, and the losses
          title: test accuracy per epoch
          x_label: epoch
          y_label: accuracy

  evaluate:
    matrix:
      model: ${models}
      seed: ${seeds}
    cmd: >-
      pantry evaluate run=runs/dvc/train/${item.model}_s${item.seed} data=[datasets/dvc/eval]
      out=runs/dvc/eval/${item.model}_s${item.seed} progress=false
    deps:
      - runs/dvc/train/${item.model}_s${item.seed}/checkpoint.pt
      - datasets/dvc/eval
      - pantry/world
      - pantry/expert
      - pantry/dataset
      - pantry/model
      - pantry/train
      - pantry/evaluate
      - pantry/cli
      - pantry/config.py
      - pantry/keys.py
      - pantry/atomic.py
      - pantry/errors.py
      - pantry/provenance.py
      - pantry/progress.py
      - pantry/parquet.py
      - pantry/outputs.py
      - conf/evaluate.yaml
    outs:
      - runs/dvc/eval/${item.model}_s${item.seed}/evaluation.parquet
      - runs/dvc/eval/${item.model}_s${item.seed}/provenance.json
      - runs/dvc/eval/${item.model}_s${item.seed}/.pantry-output.json
    metrics:
      - runs/dvc/eval/${item.model}_s${item.seed}/metrics.json
    plots:
      - runs/dvc/eval/${item.model}_s${item.seed}/accuracy_per_object_count.csv:
          x: n_objects
          y: accuracy
          title: zero-shot accuracy per object count
          x_label: objects in the scene
          y_label: accuracy

  # Closed-loop rollouts of the first seed's run of `rollout_model`, as `pantry reproduce` runs them.
  # (Evaluations and rollouts sit beside the runs, not in them: a rerun of `train` replaces its
  # folder whole, and the report matches them to their run by checkpoint hash.)
  rollout:
    matrix:
      policy: ${rollout_policies}
      n: ${rollout_objects}
    cmd: >-
      pantry rollout run=runs/dvc/train/${rollout_model}_s${seeds[0]} policy=${item.policy} n_objects=${item.n}
      episodes=${rollout_episodes} seed=${rollout_seed}
      out=runs/dvc/rollout/${item.policy}_n${item.n} progress=false
    deps:
      - runs/dvc/train/${rollout_model}_s${seeds[0]}/checkpoint.pt
      - datasets/dvc/train
      - pantry/world
      - pantry/expert
      - pantry/dataset
      - pantry/model
      - pantry/train
      - pantry/rollout
      - pantry/sim
      - pantry/cli
      - pantry/config.py
      - pantry/keys.py
      - pantry/atomic.py
      - pantry/errors.py
      - pantry/provenance.py
      - pantry/progress.py
      - pantry/paths.py
      - pantry/parquet.py
      - pantry/outputs.py
      - conf/rollout.yaml
      - conf/policy
      - conf/sim
    params:
      - conf/profile/paper.yaml:
          - rollout_model
          - rollout_episodes
          - rollout_seed
    outs:
      - runs/dvc/rollout/${item.policy}_n${item.n}/rollouts.mcap
      - runs/dvc/rollout/${item.policy}_n${item.n}/episodes.parquet
      - runs/dvc/rollout/${item.policy}_n${item.n}/provenance.json
      - runs/dvc/rollout/${item.policy}_n${item.n}/.pantry-output.json
    metrics:
      - runs/dvc/rollout/${item.policy}_n${item.n}/metrics.json

  report:
    cmd: pantry report sweep=runs/dvc out=reports/dvc
    deps:
      - runs/dvc
      - pantry/world
      - pantry/expert
      - pantry/dataset
      - pantry/model
      - pantry/train
      - pantry/rollout
      - pantry/report
      - pantry/cli
      - pantry/config.py
      - pantry/keys.py
      - pantry/atomic.py
      - pantry/errors.py
      - pantry/provenance.py
      - pantry/progress.py
      - pantry/outputs.py
      - conf/report.yaml
    outs:
      - reports/dvc/REPORT.md
      - reports/dvc/results.parquet
      - reports/dvc/rollouts.parquet
      - reports/dvc/figures
      - reports/dvc/provenance.json
      - reports/dvc/.pantry-output.json
      - reports/dvc/accuracy_per_object_count.csv
      - reports/dvc/rollout_success_per_object_count.csv

# Across runs: one line per model (mean over seeds) and one per policy. Top-level, since a
# stage's plot takes one y column and these take the profile's lists.
plots:
  - zero-shot accuracy per object count:
      template: linear
      x: n_objects
      y:
        reports/dvc/accuracy_per_object_count.csv: ${models}
      x_label: objects in the scene
      y_label: mean accuracy over seeds
  - rollout success per object count:
      template: linear
      x: n_objects
      y:
        reports/dvc/rollout_success_per_object_count.csv: ${rollout_policies}
      x_label: objects in the scene
      y_label: success rate
