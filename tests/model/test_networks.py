"""The paper's three networks: shapes, sizes, refusals and what each output may depend on."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch_geometric.nn as pyg_nn
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model import GNN, MLP, MODELS, Baseline, GraphConv, build_model
from pantry.world import sample_scene
from tests.conftest import world_config

TOL = {"rtol": 2e-5, "atol": 2e-5}


def batch_of(sizes: list[int]) -> Tensor:
    return torch.repeat_interleave(torch.arange(len(sizes)), torch.tensor(sizes))  # (N,)


def scenes(sizes: list[int], in_features: int = 6, seed: int = 0) -> tuple[Tensor, Tensor, int]:
    """Random node features, graph index and graph count for scenes of the given sizes."""
    x = torch.rand(sum(sizes), in_features, generator=torch.Generator().manual_seed(seed))
    return x, batch_of(sizes), len(sizes)


def n_params(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def graph_conv_params(fan_in: int, fan_out: int) -> int:
    return fan_in * fan_out + (fan_in * fan_out + fan_out)  # lin_root (no bias) + lin_rel


def linear_params(fan_in: int, fan_out: int) -> int:
    return fan_in * fan_out + fan_out


def test_parameter_counts_match_the_paper_layer_sizes() -> None:
    gnn = graph_conv_params(6, 50) + graph_conv_params(50, 50) + linear_params(50, 3)
    mlp = linear_params(30, 50) + linear_params(50, 50) + linear_params(50, 15)
    assert n_params(GNN()) == gnn == 650 + 5050 + 153
    assert n_params(MLP()) == mlp == 1550 + 2550 + 765
    assert n_params(Baseline()) == gnn


def test_gnn_layers_are_the_papers() -> None:
    gnn = GNN()
    assert [(c.in_channels, c.out_channels) for c in gnn.convs] == [(6, 50), (50, 50)]
    assert all(isinstance(c, GraphConv) and c.aggr == "add" for c in gnn.convs)
    assert (gnn.head.in_features, gnn.head.out_features) == (50, N_CLASSES)
    deep = GNN(hidden=8, layers=4, aggr="mean")
    assert [(c.in_channels, c.out_channels) for c in deep.convs] == [(6, 8)] + [(8, 8)] * 3


def test_mlp_layers_are_the_papers() -> None:
    shapes = [(m.in_features, m.out_features) for m in MLP().net if isinstance(m, nn.Linear)]
    assert shapes == [(30, 50), (50, 50), (50, 15)]


@pytest.mark.parametrize("name", sorted(MODELS))
def test_output_shapes(name: str) -> None:
    # geometric's relations need the box sizes; learned takes the world's constants too
    in_features = {"geometric": 9, "learned": 14}.get(name, 6)
    x, batch, n_graphs = scenes([5] * 4, in_features)
    logits = build_model(name, in_features=in_features)(x, batch, n_graphs)
    assert logits.shape == (20, N_CLASSES) and logits.dtype == torch.float32


@pytest.mark.parametrize("name", ["gnn", "baseline"])
def test_graph_networks_take_any_scene_sizes(name: str) -> None:
    x, batch, n_graphs = scenes([3, 1, 7, 5])
    assert build_model(name)(x, batch, n_graphs).shape == (16, N_CLASSES)


def test_mlp_refuses_other_object_counts() -> None:
    mlp = MLP()
    x, batch, n_graphs = scenes([5, 7, 5])
    with pytest.raises(ValueError, match="exactly 5 objects per scene, got a scene with 7"):
        mlp(x, batch, n_graphs)
    x, batch, n_graphs = scenes([4] * 5)  # 20 nodes would reshape to 4 scenes of 5 silently
    with pytest.raises(ValueError, match="got a scene with 4"):
        mlp(x, batch, n_graphs)


def test_mlp_maps_concatenated_objects_to_nodes_in_order() -> None:
    mlp = MLP()
    x, batch, n_graphs = scenes([5] * 3)
    logits = mlp(x, batch, n_graphs)  # (N, C)
    flat = mlp.net(x[5:10].reshape(1, 30))  # scene 1 alone, (1, 15)
    torch.testing.assert_close(logits[5:10], flat.view(5, N_CLASSES))


def test_baseline_ignores_the_features_and_is_the_gnn_on_zeros() -> None:
    baseline = Baseline()
    x, batch, n_graphs = scenes([5] * 4, seed=1)
    out = baseline(x, batch, n_graphs)
    torch.testing.assert_close(out, baseline(torch.randn_like(x) * 100, batch, n_graphs))
    torch.testing.assert_close(out, baseline.gnn(torch.zeros_like(x), batch, n_graphs))
    assert out.requires_grad  # it still trains: its weights see the true labels


def test_build_model_passes_kwargs_and_refuses_unknown_names() -> None:
    model = build_model("gnn", in_features=9, hidden=8, layers=3, aggr="mean")
    assert isinstance(model, GNN) and len(model.convs) == 3 and model.convs[0].in_channels == 9
    assert isinstance(build_model("mlp", n_objects=7), MLP)
    with pytest.raises(
        ValueError,
        match=r"\['attention', 'baseline', 'geometric', 'gnn', 'learned', 'mlp', 'relational'\], got 'gcn'",
    ):
        build_model("gcn")


def test_gnn_matches_the_same_network_built_from_pyg() -> None:
    gnn = GNN()
    convs = [pyg_nn.GraphConv(6, 50), pyg_nn.GraphConv(50, 50)]
    for theirs, ours in zip(convs, gnn.convs, strict=True):
        theirs.load_state_dict(ours.state_dict(), strict=True)
    sizes = [5] * 6
    x, batch, n_graphs = scenes(sizes)
    edges = [torch.ones(n, n, dtype=torch.bool).fill_diagonal_(False).nonzero().t() for n in sizes]
    edge_index = torch.cat([e + 5 * k for k, e in enumerate(edges)], dim=1)  # (2, E)
    h = x
    for conv in convs:
        h = conv(h, edge_index).relu()
    torch.testing.assert_close(gnn(x, batch, n_graphs), gnn.head(h), **TOL)


@settings(max_examples=20, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 8), min_size=1, max_size=5),
    aggr=st.sampled_from(["add", "mean"]),
    seed=st.integers(0, 2**16),
)
def test_gnn_scene_logits_do_not_depend_on_batching_or_node_order(
    sizes: list[int], aggr: str, seed: int
) -> None:
    torch.manual_seed(seed)
    gnn = GNN(aggr=aggr)
    x, batch, n_graphs = scenes(sizes, seed=seed)
    together = gnn(x, batch, n_graphs)  # dense path if the sizes are equal, else segment sums
    start = 0
    for n in sizes:
        alone = gnn(x[start : start + n], torch.zeros(n, dtype=torch.long), 1)
        torch.testing.assert_close(together[start : start + n], alone, **TOL)
        perm = torch.randperm(n)
        shuffled = gnn(x[start : start + n][perm], torch.zeros(n, dtype=torch.long), 1)
        torch.testing.assert_close(shuffled, alone[perm], **TOL)
        start += n


@pytest.mark.parametrize("aggr", ["add", "mean"])
@pytest.mark.parametrize("n", [1, 5, 15])
def test_the_frozen_one_graph_gnn_matches_pyg_and_forward_bit_for_bit(aggr: str, n: int) -> None:
    torch.manual_seed(n)
    gnn = GNN(aggr=aggr, layers=3)
    x, batch, _ = scenes([n], seed=n)
    with torch.inference_mode():
        frozen = gnn.frozen(n)(x)
        assert torch.equal(frozen, gnn(x, batch, 1))  # the planning loop's logits are forward's
    convs = [pyg_nn.GraphConv(a, 50, aggr=aggr) for a in (6, 50, 50)]
    for theirs, ours in zip(convs, gnn.convs, strict=True):
        theirs.load_state_dict(ours.state_dict(), strict=True)
    edge_index = torch.ones(n, n, dtype=torch.bool).fill_diagonal_(False).nonzero().t()  # (2, E)
    h = x
    for conv in convs:
        h = conv(h, edge_index).relu()
    torch.testing.assert_close(frozen, gnn.head(h).detach(), **TOL)


def scene_features(n: int, count: int, seed: int) -> list[np.ndarray]:
    """(n, 6) float32 features (start, goal) of `count` sampled scenes, as the planner builds them."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        scene = sample_scene(rng, n, world_config())
        out.append(np.concatenate([scene.pos, scene.goal], axis=1).astype(np.float32))
    return out


PLANNING_TOL = 1e-5  # |numpy planning logits - forward's|: float32 sums in another order


@pytest.mark.parametrize(
    ("name", "kwargs", "n"),
    [
        ("gnn", {}, 15),
        ("gnn", {"aggr": "mean", "layers": 3}, 15),
        ("gnn", {}, 1),
        ("gnn", {}, 40),
        ("mlp", {"n_objects": 15}, 15),
        ("baseline", {}, 15),
    ],
)
def test_the_numpy_planning_form_gives_forwards_logits_and_argmax(name: str, kwargs: dict, n: int) -> None:
    """The rollout's step (`ModelScorer`) runs `frozen_numpy`; its moves must be forward's."""
    torch.manual_seed(n)
    net = build_model(name, **kwargs).eval()
    planner = net.frozen_numpy(n)
    batch = torch.zeros(n, dtype=torch.int64)
    for x in scene_features(n, 20, seed=n):
        ours = planner(x)
        with torch.inference_mode():
            theirs = net(torch.from_numpy(x), batch, 1).numpy()
        assert ours.dtype == np.float32 and ours.shape == (n, N_CLASSES)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=PLANNING_TOL * max(1.0, np.abs(theirs).max()))
        assert ours.argmax(axis=1).tolist() == theirs.argmax(axis=1).tolist()
        if name == "baseline":  # computed by forward itself, once
            assert np.array_equal(ours, theirs)


def test_the_mlp_planning_form_refuses_another_object_count() -> None:
    with pytest.raises(ValueError, match="exactly 5 objects"):
        MLP(n_objects=5).frozen_numpy(6)
