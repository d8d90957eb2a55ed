"""The attention network: shapes, the loop-by-loop definition, symmetries, mixed batches."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import Tensor

from pantry.cli.app import compose_config, to_schema
from pantry.keys import N_CLASSES
from pantry.model import MODELS, Attention
from pantry.train.checkpoint import model_from_config

TOL = {"rtol": 1e-5, "atol": 1e-5}


def scenes(sizes: list[int], in_features: int = 9, seed: int = 0) -> tuple[Tensor, Tensor, int]:
    x = torch.rand(sum(sizes), in_features, generator=torch.Generator().manual_seed(seed)) * 0.8
    return x, torch.repeat_interleave(torch.arange(len(sizes)), torch.tensor(sizes)), len(sizes)


def model(in_features: int = 9, seed: int = 0) -> Attention:
    torch.manual_seed(seed)
    net = Attention(in_features=in_features, hidden=16, layers=2, heads=4).eval()
    with torch.no_grad():  # LayerNorms start as identities; draw them so that mistakes show
        for module in net.modules():
            if isinstance(module, torch.nn.LayerNorm):
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.5, 0.5)
    return net


def layer_norm(v: Tensor, norm: torch.nn.LayerNorm) -> Tensor:
    return (v - v.mean()) / torch.sqrt(v.var(unbiased=False) + norm.eps) * norm.weight + norm.bias


def reference(net: Attention, x: Tensor) -> Tensor:
    """The docstring's equations for one graph x (n, F), one receiver, head and sender at a time."""
    n = x.shape[0]
    pos, goal, sizes = x[:, 0:3], x[:, 3:6], x[:, 6:9]
    h = [net.embed(torch.cat([goal[i] - pos[i], pos[i, 2:3], goal[i, 2:3], sizes[i]])) for i in range(n)]
    for layer in net.layers:
        width = h[0].shape[0]
        d = width // layer.heads
        normed = [layer_norm(v, layer.norm_attn) for v in h]
        q, k, v = zip(*(layer.qkv(t).split(width) for t in normed), strict=True)
        new = []
        for i in range(n):
            heads = []
            for head in range(layer.heads):
                part = slice(head * d, (head + 1) * d)
                logits, values = [], []
                for j in range(n):
                    r = torch.cat([pos[j] - pos[i], goal[j] - pos[i], pos[j] - goal[i], goal[j] - goal[i],
                                   sizes[i], sizes[j]])  # fmt: skip
                    pair = layer.pair(r)
                    logits.append(q[i][part] @ k[j][part] / math.sqrt(d) + pair[head])
                    values.append(v[j][part] + pair[layer.heads :][part])
                weights = torch.softmax(torch.stack(logits), 0)
                heads.append(sum(w * val for w, val in zip(weights, values, strict=True)))
            out = h[i] + layer.out(torch.cat(heads))
            new.append(out + layer.ffn(layer_norm(out, layer.norm_ffn)))
        h = new
    return torch.stack([net.head(layer_norm(t, net.norm)) for t in h])


@pytest.mark.parametrize("sizes", [[5] * 3, [3, 1, 7], [1]])
def test_output_shapes(sizes: list[int]) -> None:
    x, batch, n_graphs = scenes(sizes)
    logits = Attention(in_features=9)(x, batch, n_graphs)
    assert logits.shape == (sum(sizes), N_CLASSES) and torch.isfinite(logits).all()


def test_dense_form_equals_the_loop_definition_and_mixed_batches_each_graph_alone() -> None:
    net = model()
    sizes = [4, 1, 3, 6]
    x, batch, n_graphs = scenes(sizes, seed=1)
    with torch.no_grad():
        together = net(x, batch, n_graphs)  # padded to 6
        slow = torch.cat([reference(net, x[batch == g]) for g in range(n_graphs)])
        alone = torch.cat(
            [net(x[batch == g], torch.zeros(n, dtype=torch.int64), 1) for g, n in enumerate(sizes)]
        )
        mixed = torch.randperm(len(batch), generator=torch.Generator().manual_seed(0))
        interleaved = net(x[mixed], batch[mixed], n_graphs)
    torch.testing.assert_close(together, slow, **TOL)
    torch.testing.assert_close(together, alone, **TOL)
    torch.testing.assert_close(interleaved, together[mixed], **TOL)


@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 9), seed=st.integers(0, 2**16), dx=st.floats(-0.5, 0.5), dy=st.floats(-0.5, 0.5))
def test_permutation_equivariant_and_translation_invariant(n: int, seed: int, dx: float, dy: float) -> None:
    net = model(seed=seed % 3)
    x, batch, _ = scenes([n], seed=seed)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed))
    shifted = x.clone()
    shifted[:, [0, 3]] += dx
    shifted[:, [1, 4]] += dy
    with torch.no_grad():
        base = net(x, batch, 1)
        torch.testing.assert_close(net(x[perm], batch, 1), base[perm], **TOL)
        torch.testing.assert_close(net(shifted, batch, 1), base, **TOL)


def test_registered_config_and_bad_arguments() -> None:
    assert MODELS["attention"] is Attention
    net = model_from_config(to_schema(compose_config("train", ["model=attention"])).model)
    assert isinstance(net, Attention) and net.in_features == 9 and len(net.layers) == 3
    with pytest.raises(ValueError, match="multiple of heads"):
        Attention(hidden=10, heads=4)
    with pytest.raises(ValueError, match="in_features must be 6"):
        Attention(in_features=7)
