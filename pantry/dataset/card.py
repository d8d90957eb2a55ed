"""The dataset card: a README.md that Hugging Face `datasets` and a human both read.

Its YAML header names one config per table (`nodes`, `graphs`), so
`datasets.load_dataset(folder, "nodes")` loads one table instead of failing to
cast two different tables into one.
"""

from __future__ import annotations

from pantry import keys
from pantry.dataset.features import GRAPH_FEATURES, NODE_FEATURES, Feature


def _feature_rows(features: dict[str, Feature]) -> list[str]:
    rows = ["| column | dtype | unit | meaning |", "|---|---|---|---|"]
    for name, f in features.items():
        meaning = f.meaning
        if f.classes is not None:
            meaning += " (" + ", ".join(f"{code} = {label}" for code, label in f.classes.items()) + ")"
        rows.append(f"| `{name}` | {f.dtype} | {f.unit or ''} | {meaning} |")
    return rows


def dataset_card(info: dict) -> str:
    """The README.md text of a dataset folder, from its info (not its name: same config, same bytes)."""
    counts = info["counts"]
    cfg = info["config"]
    header = [
        "---",
        "configs:",
        f"- config_name: {keys.CONFIG_NODES}",
        f"  data_files: {keys.NODES_FILE}",
        f"- config_name: {keys.CONFIG_GRAPHS}",
        f"  data_files: {keys.GRAPHS_FILE}",
        "tags:",
        "- robotics",
        "- task-planning",
        "- graph-neural-networks",
        "---",
    ]
    body = [
        f"# pantry dataset: {cfg['n_objects']} objects, seed {info['seed']}",
        "",
        f"{counts['graphs']} states of {counts['episodes']} expert episodes with "
        f"{cfg['n_objects']} objects each (seed {info['seed']}, pantry {info['pantry_version']}, "
        f"schema version {info['schema_version']}). A state is a fully connected graph: one node per "
        "object; the expert's label for each node is what to do with the object now.",
        "",
        f"- `{keys.NODES_FILE}`: one row per object per state, sorted by `graph_id, node`.",
        f"- `{keys.GRAPHS_FILE}`: one row per state, sorted by `graph_id`: the expert's move.",
        f"- `{keys.INFO_FILE}`: the generator config, counts, features, per-column stats, sha256 of each file.",
        "",
        "```python",
        "import datasets",
        f'nodes = datasets.load_dataset("path/to/dataset", "{keys.CONFIG_NODES}", split="train")',
        "```",
        "",
        "The `train` split is the whole dataset: pantry splits by episode when it trains and saves",
        "the membership in each run's `split.parquet`.",
        "",
        f"## `{keys.CONFIG_NODES}`",
        "",
        *_feature_rows(NODE_FEATURES),
        "",
        f"## `{keys.CONFIG_GRAPHS}`",
        "",
        *_feature_rows(GRAPH_FEATURES),
        "",
        "Written by `pantry generate`; the full contract is the project's docs/data.md.",
    ]
    return "\n".join(header + body) + "\n"
