"""A dataset folder as PyTorch Geometric `Data` objects, one per state.

PyG is not one of pantry's dependencies, so it is imported only when asked for:

    from pantry.dataset import to_pyg
    graphs = to_pyg("datasets/n5_s0")           # list[torch_geometric.data.Data]
    loader = torch_geometric.loader.DataLoader(graphs, batch_size=64)

Each `Data` holds the paper's node features `x = (pos, goal)`, the expert's labels
`y`, the complete graph without self loops as `edge_index`, and every raw column
of both tables (so nothing needs a second look-up in the Parquet files).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pantry import keys
from pantry.dataset.reader import read_tables
from pantry.errors import PantryError


def complete_edge_index(n: int) -> np.ndarray:
    """(2, n*(n-1)) int64: every ordered pair of distinct nodes, source row first."""
    src, dst = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    keep = src != dst
    return np.stack([src[keep], dst[keep]]).astype(np.int64)


def to_pyg(path: str | Path) -> list:
    """Every state of dataset folder `path` as a `torch_geometric.data.Data`, in graph_id order.

    Per node: `x` (n, 6) float32 = pos_x..z, goal_x..z; `y` (n,) int64 labels;
    `pos`, `goal`, `sizes` (n, 3) float64 as stored; `node` (n,) and `object_type`
    (list of n names). Per graph: `graph_id`, `episode_id`, `step`, `action_node`,
    `action_kind` ints and `dest` (1, 3) float64, so a DataLoader batch stacks them.
    """
    try:
        import torch
        from torch_geometric.data import Data
    except ImportError:
        raise PantryError(
            "to_pyg needs PyTorch Geometric: pip install torch_geometric (pantry does not depend on it)"
        ) from None
    nodes, graphs, _ = read_tables(path)

    def stack(names: tuple[str, ...]) -> np.ndarray:
        return np.stack([nodes.column(n).to_numpy() for n in names], axis=1)  # (N, 3)

    pos, goal, size = stack(keys.POS), stack(keys.GOAL), stack(keys.SIZE)
    label = nodes.column(keys.LABEL).to_numpy().astype(np.int64)
    node = nodes.column(keys.NODE).to_numpy().astype(np.int64)
    object_type = nodes.column(keys.OBJECT_TYPE).to_pylist()
    g = {name: graphs.column(name).to_numpy() for name in graphs.column_names}
    dest = np.stack([g[n] for n in keys.DEST], axis=1)  # (G, 3)
    starts = np.concatenate([[0], np.cumsum(g[keys.N_OBJECTS].astype(np.int64))])
    edges = {}
    out = []
    for i in range(graphs.num_rows):
        rows = slice(int(starts[i]), int(starts[i + 1]))
        n = rows.stop - rows.start
        if n not in edges:
            edges[n] = torch.from_numpy(complete_edge_index(n))
        out.append(
            Data(
                x=torch.from_numpy(np.concatenate([pos[rows], goal[rows]], axis=1).astype(np.float32)),
                y=torch.from_numpy(label[rows]),
                edge_index=edges[n],
                pos=torch.from_numpy(pos[rows]),
                goal=torch.from_numpy(goal[rows]),
                sizes=torch.from_numpy(size[rows]),  # not `size`: Data.size() is a method
                node=torch.from_numpy(node[rows]),
                object_type=object_type[rows],
                graph_id=int(g[keys.GRAPH_ID][i]),
                episode_id=int(g[keys.EPISODE_ID][i]),
                step=int(g[keys.STEP][i]),
                action_node=int(g[keys.ACTION_NODE][i]),
                action_kind=int(g[keys.ACTION_KIND][i]),
                dest=torch.from_numpy(dest[i : i + 1]),
                num_nodes=n,
            )
        )
    return out
