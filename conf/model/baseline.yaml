# The paper's input-independent reference: the GNN trained on zero inputs with the true labels.
name: baseline
hidden: 50
layers: 2
aggr: add
include_sizes: false
