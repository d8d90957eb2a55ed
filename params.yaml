# Sizes of the DVC pipeline (dvc.yaml); `dvc repro` reruns only the stages whose params changed.
train_objects: 5
train_graphs: 1000
train_seed: 0
eval_objects: "1,2,3,4,5,6,7,8,9,10,11,12,13,14,15"  # a Hydra sweep list
eval_graphs: 1000
eval_seed: 1000
epochs: 100
models: [gnn, mlp, baseline]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
