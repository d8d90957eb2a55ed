"""The dataset card: a README.md that Hugging Face `datasets` and a human both read.

Its YAML header names one config per table (`nodes`, `graphs`), each the files of
its own folder, so `datasets.load_dataset(folder, "nodes")` loads one table; its
`dataset_info` gives each config's features, with `label` and `action_kind` as
`ClassLabel`s that carry their class names.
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


def class_names(classes: dict[int, str]) -> list[str]:
    """A ClassLabel's names, codes 0..max: a code no row holds (action_kind's 1) takes the label's name."""
    return [classes.get(code, keys.LABEL_NAMES[code]) for code in range(max(classes) + 1)]


def _features_yaml(config: str, features: dict[str, Feature]) -> list[str]:
    rows = [f"- config_name: {config}", "  features:"]
    for name, f in features.items():
        rows.append(f"  - name: {name}")
        if f.classes is None:
            rows.append(f"    dtype: {f.dtype}")
            continue
        rows += ["    dtype:", "      class_label:", "        names:"]
        rows += [f"          '{code}': {label}" for code, label in enumerate(class_names(f.classes))]
    return rows


def dataset_card(info: dict) -> str:
    """The README.md text of a dataset folder, from its info (not its name: same config, same bytes)."""
    counts = info["counts"]
    cfg = info["config"]
    header = [
        "---",
        "configs:",
        f"- config_name: {keys.CONFIG_NODES}",
        f"  data_files: {keys.NODES_DIR}/*.parquet",
        f"- config_name: {keys.CONFIG_GRAPHS}",
        f"  data_files: {keys.GRAPHS_DIR}/*.parquet",
        "dataset_info:",
        *_features_yaml(keys.CONFIG_NODES, NODE_FEATURES),
        *_features_yaml(keys.CONFIG_GRAPHS, GRAPH_FEATURES),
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
        f"- `{keys.NODES_DIR}/`: one row per object per state, sorted by `graph_id, node`.",
        f"- `{keys.GRAPHS_DIR}/`: one row per state, sorted by `graph_id`: the expert's move.",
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
