# The paper's protocol as a DVC pipeline: generate -> train -> evaluate -> rollout -> report.
#
# One protocol: the sizes come from params.yaml, which DVC composes with Hydra from
# conf/dvc_params.yaml before every `dvc exp run` (.dvc/config's [hydra] section): by default
# conf/profile/paper.yaml, the very file `pantry reproduce profile=paper` reads, and
# `dvc exp run -S profile=smoke` (any conf/profile option) runs another profile's stages;
# `dvc exp run -S epochs=50` changes one value. `dvc repro` runs params.yaml as it is
# (committed: the paper profile). Each stage lists the params it uses, and depends on the
# pantry package as one folder. The table, catalog and expert come from conf/world and
# conf/expert, as for every `pantry` stage.
#
# `dvc exp show` stays readable: the one metrics file is the report's reports/dvc/metrics.json
# (per model its mean test accuracy and its accuracy at the largest object count, per policy
# and count its success rate); each run's own metrics.json is a cached output, shown with
# `dvc metrics show runs/dvc/train/gnn_s0/metrics.json` (any path). The evaluations depend on
# the training folder as one dep, not on one checkpoint per model and seed.

stages:
  generate:
    cmd: >-
      pantry generate n_objects=${train_objects} n_graphs=${train_graphs} seed=${train_seed}
      out=datasets/dvc/train progress=false
    deps: &generate_code
      - pantry
      - conf/generate.yaml
      - conf/world
      - conf/expert
    params:
      - params.yaml:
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
      - params.yaml:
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
      - pantry
      - conf/train.yaml
      - conf/model
    params:
      - params.yaml:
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
      - runs/dvc/train
      - datasets/dvc/eval
      - pantry
      - conf/evaluate.yaml
    outs:
      - runs/dvc/eval/${item.model}_s${item.seed}/evaluation.parquet
      - runs/dvc/eval/${item.model}_s${item.seed}/provenance.json
      - runs/dvc/eval/${item.model}_s${item.seed}/.pantry-output.json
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
      - pantry
      - conf/rollout.yaml
      - conf/policy
      - conf/sim
    params:
      - params.yaml:
          - rollout_model
          - rollout_episodes
          - rollout_seed
    outs:
      - runs/dvc/rollout/${item.policy}_n${item.n}/rollouts.mcap
      - runs/dvc/rollout/${item.policy}_n${item.n}/episodes.parquet
      - runs/dvc/rollout/${item.policy}_n${item.n}/provenance.json
      - runs/dvc/rollout/${item.policy}_n${item.n}/.pantry-output.json
      - runs/dvc/rollout/${item.policy}_n${item.n}/metrics.json

  report:
    cmd: pantry report sweep=runs/dvc out=reports/dvc
    deps:
      - runs/dvc
      - pantry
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
    metrics:
      - reports/dvc/metrics.json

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
