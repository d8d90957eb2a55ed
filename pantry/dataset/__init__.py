"""pantry.dataset: the Parquet contract, the generator and the readers.

`pantry.dataset.tensors` (GraphDataset, load_dataset, ...) needs torch and is not
imported here, so the generator starts without it; `to_pyg` imports torch and
PyTorch Geometric only when called.
"""

from pantry.dataset.generate import dataset_is_current, ensure_dataset, generate_tables, write_dataset
from pantry.dataset.pyg import to_pyg
from pantry.dataset.reader import dataset_files, fingerprint, is_dataset, read_info, read_tables

__all__ = [
    "dataset_files",
    "dataset_is_current",
    "ensure_dataset",
    "fingerprint",
    "generate_tables",
    "is_dataset",
    "read_info",
    "read_tables",
    "to_pyg",
    "write_dataset",
]
