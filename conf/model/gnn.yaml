# The paper's GNN: GraphConv(6->50), ReLU, GraphConv(50->50), ReLU, Linear(50->3).
name: gnn
hidden: 50
layers: 2
aggr: add
include_sizes: false
