"""pantry: graph neural networks as task planners for reorganising a pantry."""

__version__ = "0.1.0"
