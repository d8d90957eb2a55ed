"""The learned-relations network: raw inputs only, its symmetries, its cut-off, and learning."""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import Tensor

import pantry.model.learned as learned_module
from pantry.config import ModelConfig
from pantry.dataset.tensors import GraphDataset
from pantry.errors import PantryError
from pantry.keys import INTERMEDIATE, LEAVE, N_CLASSES, TARGET, WORLD_FEATURES
from pantry.model import MODELS, Learned
from pantry.model.learned import IN_FEATURES, boxes, candidate_pairs
from pantry.train.checkpoint import model_from_config
from pantry.world.scene import Scene, Table

WORLD = [0.8, 0.6, 0.3, 0.01, 0.03]  # conf/world/table.yaml, in WORLD_FEATURES' order


def batch_of(sizes: list[int]) -> Tensor:
    return torch.repeat_interleave(torch.arange(len(sizes)), torch.tensor(sizes))


def scenes(sizes: list[int], seed: int = 0, world: list[float] = WORLD) -> tuple[Tensor, Tensor, int]:
    """Random boxes crowded on a 0.5 m square (many touch, stack or overlap), with the world's
    constants: x (N, 14), batch, n_graphs."""
    gen = torch.Generator().manual_seed(seed)
    n = sum(sizes)
    pos = torch.rand(n, 3, generator=gen) * torch.tensor([0.5, 0.5, 0.2])
    goal = torch.rand(n, 3, generator=gen) * torch.tensor([0.5, 0.5, 0.2])
    on_table = torch.rand(n, 2, generator=gen) < 0.5
    pos[on_table[:, 0], 2] = 0.0
    goal[on_table[:, 1], 2] = 0.0
    size = 0.03 + torch.rand(n, 3, generator=gen) * 0.15
    constants = torch.tensor(world).expand(n, -1)
    return torch.cat([pos, goal, size, constants], dim=1), batch_of(sizes), len(sizes)


def network(seed: int = 0) -> Learned:
    torch.manual_seed(seed)
    net = Learned(hidden=16, layers=3).eval()
    with torch.no_grad():  # LayerNorm starts as the identity; draw it so that a mistake shows
        for norm in net.norms:
            norm.weight.uniform_(0.5, 1.5)
            norm.bias.uniform_(-0.5, 0.5)
    return net


def test_no_predicate_of_the_world_reaches_it() -> None:
    # the module computes from its inputs alone: it imports nothing of the world, the expert
    # or the predicate network, and its input is the raw columns and the world's constants
    tree = ast.parse(Path(learned_module.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert imported <= {"__future__", "dataclasses", "torch", "pantry.keys", "pantry.model.dense"}
    assert IN_FEATURES == 9 + len(WORLD_FEATURES) == 14
    cfg = ModelConfig(name="learned", aggr="max", include_sizes=True, hidden=8, layers=2)
    assert cfg.in_features == 14 and cfg.include_world
    assert isinstance(model_from_config(cfg), Learned) and MODELS["learned"] is Learned


def test_shapes_on_mixed_sizes_and_a_lone_object() -> None:
    x, batch, g = scenes([1, 4, 7])
    out = network()(x, batch, g)
    assert out.shape == (12, N_CLASSES) and bool(torch.isfinite(out).all())


def test_equivariant_to_permuting_the_objects() -> None:
    net = network(1)
    x, batch, g = scenes([6, 6], seed=2)
    perm = torch.cat(
        [torch.randperm(6, generator=torch.Generator().manual_seed(3)), 6 + torch.arange(6).flip(0)]
    )
    torch.testing.assert_close(net(x[perm], batch, g), net(x, batch, g)[perm], rtol=1e-5, atol=1e-5)


def test_invariant_to_scaling_the_whole_world() -> None:
    # every length, the world's constants with them, times 2.5: the expert's labels do not
    # change (all its rules compare lengths with lengths), nor does the network's output
    net = network(4)
    x, batch, g = scenes([5, 8], seed=5)
    torch.testing.assert_close(net(x * 2.5, batch, g), net(x, batch, g), rtol=1e-4, atol=1e-4)


def test_objects_beyond_the_reach_do_not_see_each_other() -> None:
    # two crowded groups 0.9 m apart on a wide table: each object's logits are those of its
    # group scored alone (nothing passes between footprints further apart than the reach)
    net = network(6)
    world = [2.0, 0.6, 0.3, 0.01, 0.03]
    a, _, _ = scenes([4], seed=7, world=world)
    b, _, _ = scenes([5], seed=8, world=world)
    b[:, 0] += 0.9
    b[:, 3] += 0.9
    together = net(torch.cat([a, b]), batch_of([9]), 1)
    torch.testing.assert_close(together[:4], net(a, batch_of([4]), 1), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(together[4:], net(b, batch_of([5]), 1), rtol=1e-5, atol=1e-5)


def test_candidate_pairs_match_a_loop_over_pairs() -> None:
    x, batch, g = scenes([3, 9, 6], seed=9)
    lo, hi = boxes(x)  # in units of the clearance: the reach is 2 of them
    receiver, sender = candidate_pairs(lo, hi, batch, g, reach=2.0)
    got = set(zip(receiver.tolist(), sender.tolist(), strict=True))
    want = set()
    for i, j in itertools.product(range(len(x)), repeat=2):
        if i == j or batch[i] != batch[j]:
            continue
        gaps = []
        for bi, bj in itertools.product(range(2), repeat=2):
            over = [min(hi[i, bi, a], hi[j, bj, a]) - max(lo[i, bi, a], lo[j, bj, a]) for a in range(2)]
            gaps.append(-min(over))
        if min(gaps) < 2.0:
            want.add((i, j))
    assert got == want and len(got) > 0


def test_refuses_a_world_without_clearance_and_the_wrong_width() -> None:
    x, batch, g = scenes([3])
    x[:, -1] = 0.0
    with pytest.raises(ValueError, match="gripper_clearance > 0"):
        network()(x, batch, g)
    with pytest.raises(ValueError, match="in_features must be 14"):
        Learned(in_features=9)
    with pytest.raises(ValueError, match="max only"):
        ModelConfig(name="learned", aggr="add", include_sizes=True)


def test_dataset_features_carry_the_world() -> None:
    zeros = torch.zeros(3, 3)
    data = GraphDataset(zeros, zeros, zeros, torch.zeros(3, dtype=torch.int64), torch.tensor([0, 0, 1]),
                        torch.tensor([2, 1]), torch.arange(2))  # fmt: skip
    with pytest.raises(PantryError, match="records no world"):
        data.features(True, True)
    data.world = torch.tensor([WORLD, [1.0, 2.0, 3.0, 4.0, 5.0]])
    x = data.features(True, True)
    assert x.shape == (3, 14) and x[2, 9:].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert data.subset(torch.tensor([1])).world.tolist() == [[1.0, 2.0, 3.0, 4.0, 5.0]]


def two_cubes(gen: np.random.Generator, blocked: bool) -> tuple[np.ndarray, np.ndarray]:
    """Cube B (5 cm) at its goal; cube A 15 cm beside it, its goal either on B's other side
    (A: target, B: leave) or overlapping B (A cannot go: leave; B stands in an open object's
    goal and is free: intermediate). Returns x (2, 14) and the labels derived by hand."""
    b = np.array([gen.uniform(0.25, 0.55), gen.uniform(0.2, 0.4), 0.0])
    side = gen.choice([-1.0, 1.0])
    axis = gen.integers(2)
    a = b.copy()
    a[axis] += side * 0.15
    goal_a = b.copy()
    if blocked:
        goal_a[:2] += gen.uniform(-0.03, 0.03, size=2)
    else:
        goal_a[axis] -= side * 0.15
    pos, goal = np.stack([a, b]), np.stack([goal_a, b])
    size = np.full((2, 3), 0.05)
    x = np.concatenate([pos, goal, size, np.tile(WORLD, (2, 1))], axis=1)
    labels = np.array([LEAVE, INTERMEDIATE] if blocked else [TARGET, LEAVE])
    return x, labels


def test_learns_which_goal_is_blocked_from_the_offsets_alone() -> None:
    from pantry.expert.labels import label_state  # the hand derivation, checked by the world's rules

    gen = np.random.default_rng(0)

    def draw(k: int) -> tuple[Tensor, Tensor]:
        xs, ys = zip(*(two_cubes(gen, bool(i % 2)) for i in range(k)), strict=True)
        return torch.tensor(np.concatenate(xs), dtype=torch.float32), torch.tensor(np.concatenate(ys))

    for i in range(4):
        x, y = two_cubes(gen, bool(i % 2))
        scene = Scene(["cube", "cube"], x[:, 6:9], x[:, 0:3], x[:, 3:6], Table(0.8, 0.6, 0.3, 0.03))
        assert label_state(scene).tolist() == y.tolist()
    x_train, y_train = draw(256)
    x_test, y_test = draw(200)
    torch.manual_seed(0)
    net = Learned(hidden=16, layers=2)
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-2)
    batch_train, batch_test = batch_of([2] * 256), batch_of([2] * 200)
    for _ in range(150):
        loss = torch.nn.functional.cross_entropy(net(x_train, batch_train, 256), y_train)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        accuracy = (net(x_test, batch_test, 200).argmax(1) == y_test).float().mean()
    assert accuracy >= 0.97


def test_trains_from_a_generated_dataset_with_its_worlds_constants(tmp_path: Path) -> None:
    # the pipeline hands the network the world each dataset was generated in: table_large's
    # work area grown for 12 objects (sqrt(12 / 10) x 0.8 m), its clearance as the unit
    from pantry.cli.app import compose_config, to_schema
    from pantry.dataset import write_dataset
    from pantry.dataset.tensors import load_dataset
    from pantry.train.loop import train

    data = tmp_path / "n12"
    overrides = ["world=table_large", "n_objects=12", "n_graphs=30", "seed=3", "progress=false"]
    write_dataset(data, to_schema(compose_config("generate", overrides)))
    world = load_dataset(data).world
    assert world.shape == (30, 5)
    torch.testing.assert_close(world[0], torch.tensor([0.8 * 1.2**0.5, 0.6 * 1.2**0.5, 0.3, 0.01, 0.03]))
    overrides = [f"data={data}", f"out={tmp_path / 'run'}", "model=learned", "model.hidden=8", "epochs=1",
                 "progress=false"]  # fmt: skip
    final = train(to_schema(compose_config("train", overrides)))
    assert 0.0 <= final["train_accuracy"] <= 1.0


def test_kept_pairs_are_the_forward_passs_own() -> None:
    # what the probe reads (scripts/probe_learned.py): the same logits, one (E, H) activation
    # and message per round, on exactly the pairs candidate_pairs finds
    net = network(10)
    x, batch, g = scenes([4, 7], seed=11)
    logits, pairs = net.run(x, batch, g, keep=True)
    torch.testing.assert_close(logits, net(x, batch, g))
    receiver, sender = candidate_pairs(*boxes(x), batch, g, reach=2.0)
    assert torch.equal(pairs.receiver, receiver) and torch.equal(pairs.sender, sender)
    assert len(pairs.hidden) == len(pairs.messages) == 3
    assert all(h.shape == (len(receiver), 16) for h in pairs.hidden + pairs.messages)
    assert pairs.inputs.shape == (len(receiver), 24) and bool((torch.cat(pairs.messages) >= 0).all())


def test_saturation_comes_from_the_config_in_clearances() -> None:
    from pantry.cli.app import compose_config, to_schema

    net = model_from_config(to_schema(compose_config("train", ["model=learned"])).model)
    assert (net.reach, net.edge_clip, net.pair_low, net.pair_high) == (2.0, 2.0, -15.0, 3.0)
    # a checkpoint from before these keys existed rebuilds the first design's saturation
    old = ModelConfig(name="learned", aggr="max", include_sizes=True)
    assert (old.edge_clip, old.pair_low, old.pair_high) == (10.0, -20.0, 20.0)
    # a box 0.5 m from every edge and one 0.1 m from them saturate alike at 2 clearances
    x = torch.tensor([[0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.05, 0.05, 0.05, 1.0, 1.0, 0.3, 0.01, 0.03]])
    wide = learned_module.node_inputs(x, edge_clip=2.0)
    x[:, 9:11] = 0.2
    x[:, [0, 1, 3, 4]] = 0.1
    assert torch.equal(learned_module.node_inputs(x, edge_clip=2.0)[:, 8:16], wide[:, 8:16])
    with pytest.raises(ValueError, match="pair_low must be < 0 < model.pair_high"):
        ModelConfig(name="learned", aggr="max", include_sizes=True, pair_low=1.0)
