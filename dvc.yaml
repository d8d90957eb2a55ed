# The paper's protocol as a DVC pipeline: generate -> train -> evaluate -> report.
# `dvc repro` runs what is out of date; `dvc push` versions the datasets and runs.
# (`pantry reproduce` runs the same protocol without DVC.)
stages:
  generate:
    cmd: >-
      pantry generate n_objects=${train_objects} n_graphs=${train_graphs} seed=${train_seed}
      out=datasets/dvc/train progress=false
    deps: [pantry/world, pantry/expert, pantry/dataset, conf/generate.yaml, conf/world, conf/expert]
    params: [train_objects, train_graphs, train_seed]
    outs: [datasets/dvc/train]

  generate_eval:
    cmd: >-
      pantry generate -m n_objects=${eval_objects} n_graphs=${eval_graphs} seed=${eval_seed}
      'out=datasets/dvc/eval/n\${n_objects}' progress=false
    deps: [pantry/world, pantry/expert, pantry/dataset, conf/generate.yaml, conf/world, conf/expert]
    params: [eval_objects, eval_graphs, eval_seed]
    outs: [datasets/dvc/eval]

  train:
    matrix:
      model: ${models}
      seed: ${seeds}
    cmd: >-
      pantry train model=${item.model} seed=${item.seed} epochs=${epochs} data=datasets/dvc/train
      out=runs/dvc/${item.model}_s${item.seed} progress=false
    deps: [datasets/dvc/train, pantry/model, pantry/train, conf/train.yaml, conf/model]
    params: [epochs]
    outs:
      - runs/dvc/${item.model}_s${item.seed}/checkpoint.pt
      - runs/dvc/${item.model}_s${item.seed}/metrics.parquet
      - runs/dvc/${item.model}_s${item.seed}/config.yaml
    metrics:
      - runs/dvc/${item.model}_s${item.seed}/metrics.json:
          cache: false

  evaluate:
    matrix:
      model: ${models}
      seed: ${seeds}
    cmd: >-
      pantry evaluate run=runs/dvc/${item.model}_s${item.seed} data=[datasets/dvc/eval]
      out=runs/dvc/${item.model}_s${item.seed}/eval progress=false
    deps:
      - runs/dvc/${item.model}_s${item.seed}/checkpoint.pt
      - datasets/dvc/eval
      - pantry/evaluate
    outs:
      - runs/dvc/${item.model}_s${item.seed}/eval/evaluation.parquet
    metrics:
      - runs/dvc/${item.model}_s${item.seed}/eval/metrics.json:
          cache: false

  report:
    cmd: pantry report sweep=runs/dvc out=reports/dvc
    deps: [runs/dvc, pantry/report]
    outs: [reports/dvc]
