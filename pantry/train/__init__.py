"""pantry.train: the training loop, splits, metrics and checkpoints."""
