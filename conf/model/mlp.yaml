# The paper's NN: Linear(30->50), ReLU, Linear(50->50), ReLU, Linear(50->15) on 5 concatenated objects.
name: mlp
hidden: 50
layers: 2
n_objects: 5
include_sizes: false
