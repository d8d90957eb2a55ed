"""pantry's GraphConv against PyG's, and its two input forms against each other."""

from __future__ import annotations

import pytest
import torch
import torch_geometric.nn as pyg_nn
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import Tensor

from pantry.model import GraphConv
from pantry.model.graph_conv import equal_graph_size

# float32: the fast path sums in a different order (graph sum minus the node) than
# PyG's per-edge scatter, so results agree to rounding, not bit for bit.
TOL = {"rtol": 2e-5, "atol": 2e-5}
AGGRS = ("add", "mean")


def complete_edge_index(sizes: list[int]) -> Tensor:
    """(2, E) edges j -> i between all distinct nodes of each graph, graphs laid end to end."""
    parts, offset = [], 0
    for n in sizes:
        local = torch.ones(n, n, dtype=torch.bool).fill_diagonal_(False).nonzero().t()  # (2, e)
        parts.append(local + offset)
        offset += n
    return torch.cat(parts, dim=1) if parts else torch.empty(2, 0, dtype=torch.long)


def batch_of(sizes: list[int]) -> Tensor:
    return torch.repeat_interleave(torch.arange(len(sizes)), torch.tensor(sizes))  # (N,)


def layer_pair(
    in_channels: int, out_channels: int, aggr: str, bias: bool = True, seed: int = 0
) -> tuple[GraphConv, pyg_nn.GraphConv]:
    """Our layer and PyG's with PyG's weights loaded into ours (strict)."""
    torch.manual_seed(seed)
    theirs = pyg_nn.GraphConv(in_channels, out_channels, aggr=aggr, bias=bias)
    ours = GraphConv(in_channels, out_channels, aggr=aggr, bias=bias)
    ours.load_state_dict(theirs.state_dict(), strict=True)
    return ours, theirs


def output_and_grads(layer: torch.nn.Module, x: Tensor, probe: Tensor, **inputs) -> dict:
    """Forward output and gradients of <output, probe> w.r.t. the input and every weight."""
    x = x.detach().clone().requires_grad_(True)
    layer.zero_grad(set_to_none=True)
    out = layer(x, **inputs)
    (out * probe).sum().backward()
    result = {"out": out.detach(), "grad x": x.grad}
    result.update({f"grad {k}": p.grad for k, p in layer.named_parameters()})
    return result


def assert_same(ours: dict, theirs: dict) -> None:
    assert ours.keys() == theirs.keys()
    for key in ours:
        torch.testing.assert_close(ours[key], theirs[key], **TOL, msg=lambda m, k=key: f"{k}: {m}")


def test_state_dict_round_trips_with_pyg_strictly() -> None:
    ours, theirs = layer_pair(6, 50, "add")
    assert set(ours.state_dict()) == {"lin_rel.weight", "lin_rel.bias", "lin_root.weight"}
    fresh = pyg_nn.GraphConv(6, 50)
    fresh.load_state_dict(ours.state_dict(), strict=True)
    for key, value in theirs.state_dict().items():
        assert torch.equal(fresh.state_dict()[key], value)


def test_without_bias_matches_pyg_parameters() -> None:
    ours, theirs = layer_pair(4, 3, "add", bias=False)
    assert ours.lin_rel.bias is None
    keys = {"lin_rel.weight", "lin_root.weight"}
    assert set(ours.state_dict()) == set(theirs.state_dict()) == keys


def test_reset_parameters_redraws_weights() -> None:
    layer = GraphConv(6, 50)
    before = {k: v.clone() for k, v in layer.state_dict().items()}
    layer.reset_parameters()
    assert all(not torch.equal(before[k], v) for k, v in layer.state_dict().items())


def test_rejects_unknown_aggregation_and_mixed_inputs() -> None:
    with pytest.raises(ValueError, match="aggr must be one of"):
        GraphConv(6, 50, aggr="max")
    layer = GraphConv(2, 3)
    x, edges = torch.randn(3, 2), complete_edge_index([3])
    with pytest.raises(ValueError, match="either edge_index or batch"):
        layer(x, edges, batch=torch.zeros(3, dtype=torch.long))
    with pytest.raises(ValueError, match="edge_weight needs edge_index"):
        layer(x, edge_weight=torch.ones(6))


@settings(max_examples=30, deadline=None)
@given(
    n_nodes=st.integers(1, 12),
    n_edges=st.integers(0, 40),
    channels=st.sampled_from([(6, 50), (50, 50), (8, 3)]),  # (8, 3): transform before gather
    aggr=st.sampled_from(AGGRS),
    weighted=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_general_path_matches_pyg(
    n_nodes: int, n_edges: int, channels: tuple, aggr: str, weighted: bool, seed: int
) -> None:
    ours, theirs = layer_pair(*channels, aggr, seed=seed)
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n_nodes, channels[0], generator=g)  # (N, F)
    edge_index = torch.randint(0, n_nodes, (2, n_edges), generator=g)  # (2, E), repeats allowed
    weight = torch.rand(n_edges, generator=g) if weighted else None  # (E,)
    probe = torch.randn(n_nodes, channels[1], generator=g)  # (N, out)
    assert_same(
        output_and_grads(ours, x, probe, edge_index=edge_index, edge_weight=weight),
        output_and_grads(theirs, x, probe, edge_index=edge_index, edge_weight=weight),
    )


SIZES = {
    "one graph": [5],
    "equal sizes": [5] * 8,
    "equal one-node graphs": [1] * 4,
    "mixed sizes with a one-node graph": [3, 1, 7, 5, 2],
}


@pytest.mark.parametrize("aggr", AGGRS)
@pytest.mark.parametrize("sizes", SIZES.values(), ids=SIZES.keys())
def test_complete_path_matches_pyg(sizes: list[int], aggr: str) -> None:
    ours, theirs = layer_pair(6, 50, aggr, seed=len(sizes))
    g = torch.Generator().manual_seed(1)
    x = torch.rand(sum(sizes), 6, generator=g)  # (N, F)
    probe = torch.randn(sum(sizes), 50, generator=g)  # (N, out)
    reference = output_and_grads(theirs, x, probe, edge_index=complete_edge_index(sizes))
    fast = output_and_grads(ours, x, probe, batch=batch_of(sizes), n_graphs=len(sizes))
    assert_same(fast, reference)
    if len(sizes) == 1:  # batch=None means one graph
        assert_same(output_and_grads(ours, x, probe), reference)
    diff = (fast["out"] - reference["out"]).abs().max().item()
    print(f"{aggr} {sizes}: max |ours - pyg| = {diff:.2e}")


@settings(max_examples=25, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 9), min_size=1, max_size=6),
    aggr=st.sampled_from(AGGRS),
    hidden_first=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_complete_path_equals_general_path(
    sizes: list[int], aggr: str, hidden_first: bool, seed: int
) -> None:
    channels = (50, 50) if hidden_first else (6, 50)
    layer, _ = layer_pair(*channels, aggr, seed=seed)
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(sum(sizes), channels[0], generator=g)  # (N, F)
    probe = torch.randn(sum(sizes), channels[1], generator=g)  # (N, out)
    assert_same(
        output_and_grads(layer, x, probe, batch=batch_of(sizes), n_graphs=len(sizes)),
        output_and_grads(layer, x, probe, edge_index=complete_edge_index(sizes)),
    )


def test_complete_path_infers_graph_count_and_tolerates_unordered_nodes() -> None:
    layer, theirs = layer_pair(6, 50, "mean")
    sizes = [4, 4, 4]
    x = torch.randn(12, 6)
    expected = theirs(x, complete_edge_index(sizes))  # (N, out)
    torch.testing.assert_close(layer(x, batch=batch_of(sizes)), expected, **TOL)
    # Interleaved nodes are not the dense layout; the segment-sum path still applies.
    perm = torch.randperm(12, generator=torch.Generator().manual_seed(0))
    out = layer(x[perm], batch=batch_of(sizes)[perm], n_graphs=3)
    torch.testing.assert_close(out, expected[perm], **TOL)


def test_equal_graph_size() -> None:
    assert equal_graph_size(batch_of([3, 3, 3]), 3) == 3
    assert equal_graph_size(batch_of([2, 4]), 2) is None
    assert equal_graph_size(torch.tensor([0, 1, 0, 1]), 2) is None  # equal but interleaved
    assert equal_graph_size(batch_of([3, 3]), 3) is None  # a trailing empty graph
