"""The geometric relational network: its relations are the world's, its symmetries, locality, and learning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import Tensor

from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.dataset.reader import read_tables
from pantry.dataset.tensors import load_dataset
from pantry.errors import PantryError
from pantry.keys import N_CLASSES
from pantry.model import MODELS, Geometric, build_model
from pantry.model.geometric import PAIR_FEATURES, RELATIONS, pair_relations
from pantry.train.checkpoint import model_from_config
from pantry.train.loop import train
from pantry.world.geometry import box_corners, intersects, rests_on, side_cover

TOL = {"rtol": 1e-5, "atol": 1e-5}
CLEARANCE = 0.03
NOW, GOAL = 0, 1  # box index inside a pair of boxes


def relation(rel: Tensor, name: str, receiver_box: int, sender_box: int) -> Tensor:
    """(G, n, n) one relation for one pair of boxes, out of pair_relations' (G, n, n, 40)."""
    return rel.unflatten(-1, (2, 2, len(RELATIONS)))[..., receiver_box, sender_box, RELATIONS.index(name)]


def batch_of(sizes: list[int]) -> Tensor:
    return torch.repeat_interleave(torch.arange(len(sizes)), torch.tensor(sizes))  # (N,)


def scenes(sizes: list[int], seed: int = 0) -> tuple[Tensor, Tensor, int]:
    """Random boxes on a 0.5 m square (so that many touch, stack or overlap): pos, goal, size."""
    gen = torch.Generator().manual_seed(seed)
    n = sum(sizes)
    pos = torch.rand(n, 3, generator=gen) * torch.tensor([0.5, 0.5, 0.2])
    goal = torch.rand(n, 3, generator=gen) * torch.tensor([0.5, 0.5, 0.2])
    on_table = torch.rand(n, 2, generator=gen) < 0.5  # heights of 0 as often as not
    pos[on_table[:, 0], 2] = 0.0
    goal[on_table[:, 1], 2] = 0.0
    size = 0.03 + torch.rand(n, 3, generator=gen) * 0.15
    return torch.cat([pos, goal, size], dim=1), batch_of(sizes), len(sizes)


def network(seed: int = 0, **extra) -> Geometric:
    torch.manual_seed(seed)
    net = Geometric(hidden=16, layers=3, **extra).eval()
    with torch.no_grad():  # LayerNorm starts as the identity; draw it so that a mistake shows
        for norm in net.norms:
            norm.weight.uniform_(0.5, 1.5)
            norm.bias.uniform_(-0.5, 0.5)
    return net


def test_hand_derived_relations_on_a_small_scene() -> None:
    """A carries B; C's goal is where A stands and B's goal where C stands; D hems in A's +x side."""
    cube = [0.1, 0.1, 0.1]
    rows = [  # pos, goal, size
        ([0.2, 0.2, 0.0], [0.2, 0.2, 0.0], cube),  # A, at its goal
        ([0.2, 0.2, 0.1], [0.5, 0.2, 0.0], [0.05, 0.05, 0.05]),  # B, on A
        ([0.5, 0.2, 0.0], [0.2, 0.2, 0.0], cube),  # C
        ([0.32, 0.2, 0.0], [0.32, 0.2, 0.0], cube),  # D, 2 cm beyond A's +x face
        ([0.7, 0.5, 0.0], [0.7, 0.5, 0.0], [0.05, 0.05, 0.05]),  # E, far from all
    ]
    x = torch.tensor([p + g + s for p, g, s in rows])[None]  # (1, 5, 9)
    rel, near = pair_relations(x[..., 0:3], x[..., 3:6], x[..., 6:9], CLEARANCE)
    assert rel.shape == (1, 5, 5, PAIR_FEATURES)
    a, b, c, d, e = range(5)

    def pairs_with(name: str, rb: int, sb: int) -> set[tuple[int, int]]:
        flags = relation(rel, name, rb, sb)[0] > 0.5
        return {(i, j) for i, j in torch.nonzero(flags).tolist() if i != j}

    assert pairs_with("rests_on", NOW, NOW) == {(b, a)}
    assert pairs_with("carries", NOW, NOW) == {(a, b)}
    # C's goal box fills A's box; B's goal box sits inside C's; A's goal and C's goal coincide
    assert pairs_with("hits", NOW, GOAL) == {(a, c), (c, b)}
    assert pairs_with("hits", GOAL, NOW) == {(c, a), (b, c)}
    assert pairs_with("hits", NOW, NOW) == set()  # B on A only touches it
    assert pairs_with("+x", NOW, NOW) == {(a, d)} and pairs_with("-x", NOW, NOW) == {(d, a)}
    assert pairs_with("+y", NOW, NOW) == pairs_with("-y", NOW, NOW) == set()
    # overlaps in units of 10 cm: C's goal and A overlap by the whole cube along every axis
    over = rel.unflatten(-1, (2, 2, len(RELATIONS)))[0, a, c, NOW, GOAL, :3]
    torch.testing.assert_close(over, torch.ones(3))
    gap = rel.unflatten(-1, (2, 2, len(RELATIONS)))[0, a, d, NOW, NOW, 0]  # x: a 2 cm gap
    torch.testing.assert_close(gap, torch.tensor(-0.2))
    # near: within 6 cm (twice the clearance) by some pair of boxes; E is near no one
    near = near[0] & ~torch.eye(5, dtype=torch.bool)  # (the diagonal is masked by the network)
    assert not near[e].any() and not near[:, e].any()
    assert near[b, d] and near[c, d] and near[a, c] and torch.equal(near, near.T)


@pytest.fixture(scope="module")
def states(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "n8"
    overrides = ["n_objects=8", "n_graphs=120", "seed=3", "progress=false", "world=table_large"]
    write_dataset(out, to_schema(compose_config("generate", overrides)))
    return out


def test_relations_equal_the_worlds_predicates_on_generated_states(states: Path) -> None:
    """float32 relations in torch == the world's float64 predicates, on states the expert visits."""
    data = load_dataset(states)
    n = 8
    x = data.features(include_sizes=True).reshape(-1, n, 9)  # (G, 8, 9)
    rel, _ = pair_relations(x[..., 0:3], x[..., 3:6], x[..., 6:9], CLEARANCE)
    nodes = read_tables(states)[0]
    column = {
        c: nodes.column(c).to_numpy().reshape(-1, n) for c in nodes.column_names if c[:4] in "pos_goalsize"
    }
    pose = {
        NOW: np.stack([column[f"pos_{a}"] for a in "xyz"], -1),
        GOAL: np.stack([column[f"goal_{a}"] for a in "xyz"], -1),
    }
    size = np.stack([column[f"size_{a}"] for a in "xyz"], -1)  # (G, 8, 3)
    off = ~np.eye(n, dtype=bool)
    seen = dict.fromkeys(["hits", "sides", "rests_on"], 0)
    for rb in (NOW, GOAL):
        for sb in (NOW, GOAL):
            lo_r, hi_r = box_corners(pose[rb], size)
            lo_s, hi_s = box_corners(pose[sb], size)
            hits = intersects(lo_r[:, :, None], hi_r[:, :, None], lo_s[:, None], hi_s[:, None])
            sides = side_cover(lo_r, hi_r, lo_s, hi_s, CLEARANCE)  # (G, 8, 8, 4)
            both = rests_on(np.concatenate([lo_r, lo_s], 1), np.concatenate([hi_r, hi_s], 1))  # (G, 16, 16)
            on, carried = both[:, :n, n:], both[:, n:, :n].swapaxes(1, 2)
            assert np.array_equal(relation(rel, "hits", rb, sb).numpy()[:, off] > 0.5, hits[:, off])
            for k, side in enumerate(("+x", "-x", "+y", "-y")):
                assert np.array_equal(relation(rel, side, rb, sb).numpy()[:, off] > 0.5, sides[:, off, k])
            assert np.array_equal(relation(rel, "rests_on", rb, sb).numpy()[:, off] > 0.5, on[:, off])
            assert np.array_equal(relation(rel, "carries", rb, sb).numpy()[:, off] > 0.5, carried[:, off])
            seen["hits"] += hits[:, off].sum()
            seen["sides"] += sides[:, off].sum()
            seen["rests_on"] += on[:, off].sum()
    assert all(v > 20 for v in seen.values()), seen  # the states hold each relation many times


def test_registered_built_from_config_and_refuses_bad_arguments() -> None:
    assert MODELS["geometric"] is Geometric
    net = model_from_config(to_schema(compose_config("train", ["model=geometric"])).model)
    assert isinstance(net, Geometric)
    assert (net.hidden, len(net.norms), net.aggr, net.clearance) == (64, 4, "max", 0.03)
    with pytest.raises(ValueError, match=r"in_features must be 9 .*, got 6"):
        build_model("geometric", in_features=6)
    with pytest.raises(ValueError, match="clearance must be > 0, got 0"):
        Geometric(clearance=0)
    with pytest.raises(PantryError, match="needs model.include_sizes=true"):
        to_schema(compose_config("train", ["model=geometric", "model.include_sizes=false"]))


@pytest.mark.parametrize("sizes", [[5] * 4, [3, 1, 7, 5], [1] * 3])
def test_output_shapes(sizes: list[int]) -> None:
    x, batch, n_graphs = scenes(sizes)
    logits = network()(x, batch, n_graphs)
    assert logits.shape == (sum(sizes), N_CLASSES) and torch.isfinite(logits).all()


@settings(max_examples=15, deadline=None)
@given(n=st.integers(1, 9), seed=st.integers(0, 2**16), dx=st.floats(-0.5, 0.5), dy=st.floats(-0.5, 0.5))
def test_permutation_equivariant_and_translation_invariant(n: int, seed: int, dx: float, dy: float) -> None:
    net = network()
    x, batch, _ = scenes([n], seed=seed)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed))
    # shifts by multiples of 1/64 m keep every float32 coordinate difference exact
    shifted = x.clone()
    shifted[:, [0, 3]] += round(dx * 64) / 64
    shifted[:, [1, 4]] += round(dy * 64) / 64
    with torch.no_grad():
        base = net(x, batch, 1)
        torch.testing.assert_close(net(x[perm], batch, 1), base[perm], **TOL)
        torch.testing.assert_close(net(shifted, batch, 1), base, **TOL)


def test_mixed_sizes_equal_each_graph_alone() -> None:
    net = network(aggr="max+add+mean")
    sizes = [3, 1, 7, 5, 2, 7]
    x, batch, n_graphs = scenes(sizes, seed=2)
    with torch.no_grad():
        together = net(x, batch, n_graphs)  # padded to 7 objects
        alone = [net(x[batch == g], torch.zeros(n, dtype=torch.int64), 1) for g, n in enumerate(sizes)]
    torch.testing.assert_close(together, torch.cat(alone), **TOL)


def test_far_objects_send_nothing() -> None:
    """A second group of boxes 5 m away changes no logit of the first: messages are local."""
    net = network()
    x, _, _ = scenes([6], seed=4)
    far = x.clone()
    far[:, [0, 3]] += 5.0
    with torch.no_grad():
        alone = net(x, torch.zeros(6, dtype=torch.int64), 1)
        together = net(torch.cat([x, far]), torch.zeros(12, dtype=torch.int64), 1)
    torch.testing.assert_close(together[:6], alone, **TOL)


def test_geometric_learns_far_more_than_the_gnn(tmp_path) -> None:
    """Same 300 states, same epochs: the paper's GNN scores about 67 % on the test split, the
    geometric network about 96 %."""
    data = tmp_path / "n5"
    write_dataset(data, to_schema(compose_config("generate", ["n_graphs=300", "seed=7", "progress=false"])))

    def run(name: str) -> dict:
        overrides = [f"data={data}", f"out={tmp_path / name}", f"model={name}", "epochs=12", "progress=false"]
        return train(to_schema(compose_config("train", overrides)))

    gnn, geometric = run("gnn"), run("geometric")
    assert geometric["test_accuracy"] > 0.93
    assert geometric["test_accuracy"] > gnn["test_accuracy"] + 0.2


@pytest.mark.parametrize("aggr", ["max", "max+add"])
@pytest.mark.parametrize("n", [1, 2, 9])
def test_the_frozen_planning_form_equals_the_all_pairs_forward(n: int, aggr: str) -> None:
    """Close pairs only, several scenes per call: forward's logits (to float precision) and its
    argmax, on crowded scenes where many pairs are close and many are not."""
    net = network(aggr=aggr)
    graphs = 3
    x, batch, _ = scenes([n] * graphs, seed=n)
    x[:n, [0, 3]] *= 4.0  # the first scene spread out: few close pairs
    with torch.inference_mode():
        frozen = net.frozen(n)(x)  # (graphs n, C)
        alone = torch.cat(
            [
                net.all_pairs_forward(x[batch == g], torch.zeros(n, dtype=torch.int64), 1)
                for g in range(graphs)
            ]
        )
    torch.testing.assert_close(frozen, alone, **TOL)
    assert torch.equal(frozen.argmax(dim=1), alone.argmax(dim=1))


@settings(max_examples=20, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 30), min_size=1, max_size=5),
    spread=st.sampled_from([1.0, 3.0, 8.0]),
    aggr=st.sampled_from(["max", "add", "mean", "max+add+mean"]),
    seed=st.integers(0, 2**16),
)
def test_close_pairs_forward_equals_the_all_pairs_forward(sizes, spread, aggr, seed) -> None:
    """`forward` (close pairs listed) against `all_pairs_forward` (every pair, far ones masked):
    the same logits and the same weight gradients, to float precision, mixed sizes padded."""
    net = network(aggr=aggr)
    x, batch, n_graphs = scenes(sizes, seed=seed)
    x[:, [0, 1, 3, 4]] *= spread  # from crowded (most pairs close) to sparse (few)
    out = {}
    for name, fn in (("pairs", net.forward), ("all", net.all_pairs_forward)):
        net.zero_grad()
        logits = fn(x, batch, n_graphs)
        (logits * torch.linspace(-1, 1, logits.numel()).reshape(logits.shape)).sum().backward()
        out[name] = (
            logits.detach(),
            {k: p.grad.clone() for k, p in net.named_parameters() if p.grad is not None},
        )
    torch.testing.assert_close(out["pairs"][0], out["all"][0], **TOL)
    assert out["pairs"][1].keys() == out["all"][1].keys()
    for k, grad in out["all"][1].items():
        torch.testing.assert_close(out["pairs"][1][k], grad, rtol=1e-4, atol=1e-5, msg=k)
