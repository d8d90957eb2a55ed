"""The relational network: the fast form equals the pairwise definition, symmetries, and learning."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import Tensor

from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.keys import N_CLASSES
from pantry.model import MODELS, Relational, build_model
from pantry.train.checkpoint import model_from_config
from pantry.train.loop import train

TOL = {"rtol": 1e-5, "atol": 1e-5}
AGGRS = ("max", "mean", "add")
# the extended network: combined aggregations, residual updates, LayerNorm
VARIANTS = (
    {"aggr": "max+mean"},
    {"aggr": "max+add", "residual": True},
    {"aggr": "max+mean", "residual": True, "norm": True},
)


def batch_of(sizes: list[int]) -> Tensor:
    return torch.repeat_interleave(torch.arange(len(sizes)), torch.tensor(sizes))  # (N,)


def scenes(sizes: list[int], in_features: int = 6, seed: int = 0) -> tuple[Tensor, Tensor, int]:
    """Node features on the table's scale (metres), graph index and graph count."""
    x = torch.rand(sum(sizes), in_features, generator=torch.Generator().manual_seed(seed)) * 0.8
    return x, batch_of(sizes), len(sizes)


def model(
    aggr: str = "max", in_features: int = 6, hidden: int = 16, seed: int = 0, layers: int = 2, **extra
) -> Relational:
    torch.manual_seed(seed)
    net = Relational(in_features=in_features, hidden=hidden, aggr=aggr, layers=layers, **extra).eval()
    with torch.no_grad():  # LayerNorm starts as the identity; draw it so that a mistake shows
        for module in net.modules():
            if isinstance(module, torch.nn.LayerNorm):
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.5, 0.5)
    return net


def pairwise_reference(net: Relational, x: Tensor) -> Tensor:
    """The docstring's equations for one graph x (n, F), one pair at a time: no splitting of Θ1."""
    pos, goal = x[:, 0:3], x[:, 3:6]  # (n, 3)
    sizes = x[:, 6:9]  # (n, 3) or (n, 0)
    h = torch.cat([goal - pos, pos[:, 2:3], goal[:, 2:3], sizes], dim=1)  # (n, 5 + S)
    n = x.shape[0]
    for edge, message, update, node, norm in zip(
        net.lin_edge, net.lin_message, net.lin_update, net.lin_node, net.norms, strict=True
    ):
        rows = []
        for i in range(n):
            received = []
            for j in range(n):
                if j == i:
                    continue
                r = [
                    pos[j] - pos[i],
                    goal[j] - pos[i],
                    pos[j] - goal[i],
                    goal[j] - goal[i],
                    sizes[i],
                    sizes[j],
                ]
                z = torch.cat([h[i], h[j], *r])  # (2 width + 12 + 2S,)
                received.append(message(edge(z).relu()).relu())  # (H,)
            parts = []
            for aggr in net.aggr.split("+"):
                if not received:
                    parts.append(h.new_zeros(net.hidden))
                elif aggr == "max":
                    parts.append(torch.stack(received).amax(0))
                elif aggr == "mean":
                    parts.append(torch.stack(received).mean(0))
                else:
                    parts.append(torch.stack(received).sum(0))
            new = node(update(torch.cat([h[i], *parts])).relu()).relu()  # (H,)
            if net.residual and h.shape[1] == net.hidden:
                new = h[i] + new
            if isinstance(norm, torch.nn.LayerNorm):  # by hand: over the H features of one node
                mu, var = new.mean(), new.var(unbiased=False)
                new = (new - mu) / torch.sqrt(var + norm.eps) * norm.weight + norm.bias
            rows.append(new)
        h = torch.stack(rows)  # (n, H)
    return net.head(h)  # (n, C)


def test_defaults_and_parameter_count() -> None:
    net = Relational()
    assert (net.hidden, net.aggr, len(net.lin_edge)) == (64, "max", 2)
    # Θ1 sees [h_i, h_j, r_ij]: 5 + 5 + 12 inputs in the first round, 64 + 64 + 12 after.
    assert [(m.in_features, m.out_features) for m in net.lin_edge] == [(22, 64), (140, 64)]
    assert sum(p.numel() for p in net.parameters()) == 40_067
    sized = Relational(in_features=9)
    assert [m.in_features for m in sized.lin_edge] == [8 + 8 + 18, 64 + 64 + 18]


def test_registered_and_refuses_bad_arguments() -> None:
    assert MODELS["relational"] is Relational
    assert isinstance(build_model("relational", aggr="mean"), Relational)
    with pytest.raises(ValueError, match="in_features must be 6 .* or 9 .*, got 7"):
        Relational(in_features=7)
    with pytest.raises(ValueError, match=r"aggr must be one of .* or several joined by '\+', got 'min'"):
        Relational(aggr="min")
    with pytest.raises(ValueError, match="layers must be >= 1, got 0"):
        Relational(layers=0)
    x, batch, n_graphs = scenes([5])
    with pytest.raises(ValueError, match=r"expected 9 node features, got x of shape \(5, 6\)"):
        Relational(in_features=9)(x, batch, n_graphs)


@pytest.mark.parametrize("extra", [{}, *VARIANTS])
@pytest.mark.parametrize("sizes", [[5] * 4, [3, 1, 7, 5], [1] * 3])
def test_output_shapes(sizes: list[int], extra: dict) -> None:
    x, batch, n_graphs = scenes(sizes)
    logits = Relational(layers=3, **extra)(x, batch, n_graphs)
    assert logits.shape == (sum(sizes), N_CLASSES) and logits.dtype == torch.float32
    assert torch.isfinite(logits).all()


@pytest.mark.parametrize("in_features", [6, 9])
@pytest.mark.parametrize("aggr", AGGRS)
def test_dense_form_equals_the_pairwise_definition(aggr: str, in_features: int) -> None:
    net = model(aggr, in_features)
    sizes = [4, 1, 3]
    x, batch, n_graphs = scenes(sizes, in_features, seed=1)
    with torch.no_grad():
        fast = net(x, batch, n_graphs)  # (N, C)
        slow = torch.cat([pairwise_reference(net, x[batch == g]) for g in range(n_graphs)])
    torch.testing.assert_close(fast, slow, **TOL)


@pytest.mark.parametrize("extra", VARIANTS)
def test_extended_network_equals_the_pairwise_definition(extra: dict) -> None:
    net = model(in_features=9, layers=3, **extra)
    sizes = [4, 1, 3, 6]
    x, batch, n_graphs = scenes(sizes, 9, seed=5)
    with torch.no_grad():
        fast = net(x, batch, n_graphs)  # (N, C): mixed sizes, the padded path
        slow = torch.cat([pairwise_reference(net, x[batch == g]) for g in range(n_graphs)])
        alone = torch.cat(
            [net(x[batch == g], torch.zeros(n, dtype=torch.int64), 1) for g, n in enumerate(sizes)]
        )
    torch.testing.assert_close(fast, slow, **TOL)
    torch.testing.assert_close(fast, alone, **TOL)


@pytest.mark.parametrize("extra", [{"aggr": "max"}, {"aggr": "add"}, *VARIANTS])
@pytest.mark.parametrize("n", [1, 2, 7])
def test_the_frozen_planning_form_matches_the_definition_and_forward_bit_for_bit(n: int, extra: dict) -> None:
    net = model(in_features=9, layers=3, **extra)
    graphs = 3  # a lookahead scores several successor states of one scene in one call
    x, batch, _ = scenes([n] * graphs, 9, seed=n)
    with torch.inference_mode():
        frozen = net.frozen(n)
        for g in range(graphs):
            one = x[batch == g]
            assert torch.equal(frozen(one), net(one, torch.zeros(n, dtype=torch.int64), 1))
        together = frozen(x)  # (graphs n, C)
        slow = torch.cat([pairwise_reference(net, x[batch == g]) for g in range(graphs)])
    torch.testing.assert_close(together, slow, **TOL)


@settings(max_examples=15, deadline=None)
@given(
    n=st.integers(1, 9),
    seed=st.integers(0, 2**16),
    extra=st.sampled_from(VARIANTS),
    dx=st.floats(-0.5, 0.5),
    dy=st.floats(-0.5, 0.5),
)
def test_extended_network_symmetries(n: int, seed: int, extra: dict, dx: float, dy: float) -> None:
    """Permuting the objects permutes the logits; sliding the scene in x, y changes nothing."""
    net = model(in_features=9, layers=3, **extra)
    x, batch, _ = scenes([n], 9, seed=seed)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed))  # (n,)
    shifted = x.clone()
    shifted[:, [0, 3]] += dx
    shifted[:, [1, 4]] += dy
    with torch.no_grad():
        base = net(x, batch, 1)
        torch.testing.assert_close(net(x[perm], batch, 1), base[perm], **TOL)
        torch.testing.assert_close(net(shifted, batch, 1), base, **TOL)


@pytest.mark.parametrize("aggr", AGGRS)
def test_mixed_sizes_equal_each_graph_alone(aggr: str) -> None:
    net = model(aggr)
    sizes = [3, 1, 7, 5, 2, 7]
    x, batch, n_graphs = scenes(sizes, seed=2)
    with torch.no_grad():
        together = net(x, batch, n_graphs)  # (N, C), padded to 7 nodes
        alone = [net(x[batch == g], torch.zeros(n, dtype=torch.int64), 1) for g, n in enumerate(sizes)]
    torch.testing.assert_close(together, torch.cat(alone), **TOL)
    # Contiguous graphs in any order of their ids: each node still gets its own graph's logits.
    order = torch.cat([torch.nonzero(batch == g).flatten() for g in (3, 0, 5, 1, 4, 2)])  # (N,)
    with torch.no_grad():
        shuffled = net(x[order], batch[order], n_graphs)
    torch.testing.assert_close(shuffled, together[order], **TOL)
    # Nodes of different graphs interleaved: still each graph's own logits.
    mixed = torch.randperm(len(batch), generator=torch.Generator().manual_seed(0))  # (N,)
    with torch.no_grad():
        torch.testing.assert_close(net(x[mixed], batch[mixed], n_graphs), together[mixed], **TOL)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 9), seed=st.integers(0, 2**16), aggr=st.sampled_from(AGGRS))
def test_permuting_objects_permutes_the_logits(n: int, seed: int, aggr: str) -> None:
    net = model(aggr)
    x, batch, _ = scenes([n], seed=seed)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed))  # (n,)
    with torch.no_grad():
        torch.testing.assert_close(net(x[perm], batch, 1), net(x, batch, 1)[perm], **TOL)


@settings(max_examples=25, deadline=None)
@given(
    dx=st.floats(-0.5, 0.5),
    dy=st.floats(-0.5, 0.5),
    seed=st.integers(0, 2**16),
    in_features=st.sampled_from([6, 9]),
)
def test_shifting_a_scene_across_the_table_keeps_the_logits(
    dx: float, dy: float, seed: int, in_features: int
) -> None:
    net = model("max", in_features)
    x, batch, n_graphs = scenes([5, 2], in_features, seed=seed)
    shifted = x.clone()
    shifted[:, [0, 3]] += dx  # pos_x and goal_x
    shifted[:, [1, 4]] += dy  # pos_y and goal_y
    with torch.no_grad():
        torch.testing.assert_close(net(shifted, batch, n_graphs), net(x, batch, n_graphs), **TOL)


def test_heights_are_absolute() -> None:
    # The table is at z = 0 (on the table or on something?): a lift changes the answer.
    net = model("max")
    x, batch, n_graphs = scenes([5])
    lifted = x.clone()
    lifted[:, [2, 5]] += 0.1  # pos_z and goal_z
    with torch.no_grad():
        assert not torch.allclose(net(lifted, batch, n_graphs), net(x, batch, n_graphs), **TOL)


@pytest.mark.parametrize("aggr", AGGRS)
def test_an_object_alone_gets_a_zero_message(aggr: str) -> None:
    net = model(aggr)
    x, batch, n_graphs = scenes([1, 1, 4], seed=3)
    with torch.no_grad():
        before = net(x, batch, n_graphs)  # (6, C)
        for layer in (*net.lin_edge, *net.lin_message):  # the message functions only
            layer.weight.normal_()
            layer.bias.normal_()
        after = net(x, batch, n_graphs)
    torch.testing.assert_close(after[:2], before[:2], **TOL)  # the 1-object scenes
    assert not torch.allclose(after[2:], before[2:], **TOL)  # the 4-object scene hears its neighbours


def test_the_model_config_builds_it() -> None:
    cfg = to_schema(compose_config("train", ["model=relational"])).model
    net = model_from_config(cfg)
    assert isinstance(net, Relational) and (net.hidden, net.aggr, net.in_features) == (64, "max", 6)
    sized = model_from_config(
        to_schema(compose_config("train", ["model=relational", "model.include_sizes=true"])).model
    )
    assert sized.in_features == 9


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "n5"
    write_dataset(out, to_schema(compose_config("generate", ["n_graphs=300", "seed=7", "progress=false"])))
    return out


@pytest.mark.parametrize("name", ["relational", "relational_plus"])
def test_relational_learns_more_than_the_gnn(name: str, data: Path, tmp_path) -> None:
    def run(name: str) -> dict:
        overrides = [
            f"data={data}",
            f"out={tmp_path / name}",
            f"model={name}",
            "epochs=30",
            "split=graph",
            "progress=false",
        ]  # the paper's split, as written
        return train(to_schema(compose_config("train", overrides)))

    gnn, relational = run("gnn"), run(name)
    assert relational["test_accuracy"] > gnn["test_accuracy"] + 0.05
    assert relational["train_accuracy"] > gnn["train_accuracy"] + 0.05
