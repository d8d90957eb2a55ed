"""Datasets as flat node tensors, ready for batching into models."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch

from pantry import keys
from pantry.config import WorldConfig
from pantry.dataset.reader import read_verified
from pantry.errors import PantryError


@dataclass
class GraphDataset:
    """A batch of complete graphs as flat node tensors (nodes of a graph are contiguous)."""

    pos: torch.Tensor  # (N, 3) float32
    goal: torch.Tensor  # (N, 3) float32
    sizes: torch.Tensor  # (N, 3) float32
    y: torch.Tensor  # (N,) int64 label codes
    batch: torch.Tensor  # (N,) int64 graph index of each node
    n_objects: torch.Tensor  # (G,) int64
    episode: torch.Tensor  # (G,) int64, unique across concatenated datasets
    fingerprints: tuple[str, ...] = ()
    # (G, 5) each scene's world constants (keys.WORLD_FEATURES), None where a dataset
    # recorded no world: what a model that takes the world as input is given
    world: torch.Tensor | None = None

    @property
    def n_graphs(self) -> int:
        return len(self.n_objects)

    @property
    def ptr(self) -> torch.Tensor:
        """(G + 1,) offsets of each graph's first node."""
        return torch.cat([torch.zeros(1, dtype=torch.int64), torch.cumsum(self.n_objects, 0)])

    def features(self, include_sizes: bool = False, include_world: bool = False) -> torch.Tensor:
        """Node features: the paper's (pos, goal), optionally followed by the box sizes and
        then by the constants of the node's world (keys.WORLD_FEATURES)."""
        parts = [self.pos, self.goal, self.sizes] if include_sizes else [self.pos, self.goal]
        if include_world:
            if self.world is None:
                raise PantryError(
                    "this model takes the world's constants as inputs, but the dataset records no world"
                )
            parts.append(self.world[self.batch])
        return torch.cat(parts, dim=1)  # (N, 6), (N, 9) or (N, 14)

    def subset(self, graphs: torch.Tensor) -> GraphDataset:
        """The graphs at indices `graphs` (in that order), renumbered from 0."""
        graphs = torch.as_tensor(graphs, dtype=torch.int64)
        counts = self.n_objects[graphs]
        starts = self.ptr[graphs]
        # Node index of every node of the chosen graphs: start of its graph + rank in it.
        offsets = torch.repeat_interleave(starts - torch.cumsum(counts, 0) + counts, counts)
        nodes = offsets + torch.arange(int(counts.sum()))
        return GraphDataset(
            self.pos[nodes],
            self.goal[nodes],
            self.sizes[nodes],
            self.y[nodes],
            torch.repeat_interleave(torch.arange(len(graphs)), counts),
            counts,
            self.episode[graphs],
            self.fingerprints,
            None if self.world is None else self.world[graphs],
        )


def _tensor(table: pa.Table, names: Sequence[str]) -> torch.Tensor:
    return torch.from_numpy(np.stack([table.column(n).to_numpy() for n in names], axis=1).astype(np.float32))


def world_constants(info: dict) -> list[float] | None:
    """The keys.WORLD_FEATURES of the world a dataset was generated in (its work area grown
    for its object count, as the generator sampled it), or None when it records no world."""
    config = info.get("config")
    world = config.get("world") if isinstance(config, dict) else None
    if not isinstance(world, dict):
        return None
    names = {f for f in WorldConfig.__dataclass_fields__ if f != "objects"}
    sized = WorldConfig(**{k: v for k, v in world.items() if k in names})
    sized = sized.sized_for(int(config.get("n_objects", 0) or 0))
    return [float(getattr(sized, name)) for name in keys.WORLD_FEATURES]


def load_dataset(path: str | Path) -> GraphDataset:
    """Load one dataset folder into tensors."""
    nodes, graphs, info, digest = read_verified(path)  # one read: checked, hashed, parsed
    n_objects = torch.from_numpy(graphs.column(keys.N_OBJECTS).to_numpy().astype(np.int64))
    constants = world_constants(info)
    world = (
        None if constants is None else torch.tensor(constants, dtype=torch.float32).expand(len(n_objects), -1)
    )
    return GraphDataset(
        pos=_tensor(nodes, keys.POS),
        goal=_tensor(nodes, keys.GOAL),
        sizes=_tensor(nodes, keys.SIZE),
        y=torch.from_numpy(nodes.column(keys.LABEL).to_numpy().astype(np.int64)),
        batch=torch.repeat_interleave(torch.arange(len(n_objects)), n_objects),
        n_objects=n_objects,
        episode=torch.from_numpy(graphs.column(keys.EPISODE_ID).to_numpy().astype(np.int64)),
        fingerprints=(digest,),
        world=None if world is None else world.contiguous(),
    )


def concat_datasets(parts: Sequence[GraphDataset]) -> GraphDataset:
    """One dataset from several (e.g. mixed object counts); episode ids stay distinct."""
    if len(parts) == 1:
        return parts[0]
    episode_offsets = np.cumsum([0] + [int(p.episode.max()) + 1 for p in parts[:-1]])
    batch_offsets = np.cumsum([0] + [p.n_graphs for p in parts[:-1]])
    return GraphDataset(
        pos=torch.cat([p.pos for p in parts]),
        goal=torch.cat([p.goal for p in parts]),
        sizes=torch.cat([p.sizes for p in parts]),
        y=torch.cat([p.y for p in parts]),
        batch=torch.cat([p.batch + int(o) for p, o in zip(parts, batch_offsets)]),
        n_objects=torch.cat([p.n_objects for p in parts]),
        episode=torch.cat([p.episode + int(o) for p, o in zip(parts, episode_offsets)]),
        fingerprints=tuple(f for p in parts for f in p.fingerprints),
        world=None if any(p.world is None for p in parts) else torch.cat([p.world for p in parts]),
    )


def load_datasets(paths: Sequence[str | Path]) -> GraphDataset:
    """Load and concatenate dataset folders in the given order."""
    return concat_datasets([load_dataset(p) for p in paths])
