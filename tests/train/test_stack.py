"""Seeds trained as one stacked model: a seed's bytes do not depend on its company."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.dataset.tensors import load_dataset
from pantry.model import GNN
from pantry.train import loop
from pantry.train.checkpoint import load_checkpoint, model_from_config
from pantry.train.loop import train_many
from pantry.train.split import split_indices
from pantry.train.stack import StackedAdam, StackedModel
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "n5"
    write_dataset(out, generate_config("n_graphs=150", "seed=6"))
    return out


def config(data: Path, out: Path, seed: int, *overrides: str):
    # split=graph (the paper's): every seed's training split has one size, so seeds stack
    # (split=episode gives each seed its own split sizes, and each seed trains alone)
    args = [f"data={data}", f"out={out}", f"seed={seed}", "epochs=3", "progress=false", "split=graph"]
    return to_schema(compose_config("train", [*args, *overrides]))


@pytest.fixture
def stacks(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The number of seeds in each stack trained during the test."""
    sizes: list[int] = []
    build = loop.build_cohort

    def spy(members):
        sizes.append(len(members))
        return build(members)

    monkeypatch.setattr(loop, "build_cohort", spy)
    return sizes


def tensors(payload: dict) -> dict[str, torch.Tensor]:
    flat = {f"model.{k}": v for k, v in payload["model"].items()}
    for i, entry in payload["optimiser"]["state"].items():
        flat |= {f"adam.{i}.{k}": v for k, v in entry.items()}
    return flat


@pytest.mark.parametrize("model", ["gnn", "mlp"])
def test_a_seed_is_the_same_alone_and_in_a_stack(model: str, data: Path, tmp_path, stacks) -> None:
    alone = config(data, tmp_path / "alone", 3, f"model={model}")
    stack = [config(data, tmp_path / f"stack_s{s}", s, f"model={model}") for s in (5, 3, 7)]
    [final_alone] = train_many([alone])
    finals = train_many(stack)
    assert stacks == [1, 3]
    assert finals[1] == final_alone
    assert finals[0]["seed"] == 5 and finals[0] != final_alone
    a, b = Path(alone.out), Path(stack[1].out)
    assert (a / keys.METRICS_PARQUET).read_bytes() == (b / keys.METRICS_PARQUET).read_bytes()
    ta, tb = tensors(load_checkpoint(a)), tensors(load_checkpoint(b))
    assert ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta)


def test_stacked_training_matches_a_plain_loop(data: Path, tmp_path, stacks) -> None:
    """The simplest form: torch's Adam on one model, batches cut with GraphDataset.subset."""
    cfg = config(data, tmp_path / "run", 2, "epochs=2")
    train_many([cfg, config(data, tmp_path / "other", 9, "epochs=2")])
    assert stacks == [2]
    dataset = load_dataset(data)
    train_part = dataset.subset(split_indices(dataset, cfg.split, 0.7, 0.2, seed=2)["train"])
    torch.manual_seed(2)
    model = model_from_config(cfg.model)
    optimiser = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    order_gen = torch.Generator().manual_seed(2)
    for _ in range(2):
        order = torch.randperm(train_part.n_graphs, generator=order_gen)
        for start in range(0, len(order), cfg.batch_size):
            batch = train_part.subset(order[start : start + cfg.batch_size])
            loss = F.cross_entropy(model(batch.features(), batch.batch, batch.n_graphs), batch.y)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    saved = load_checkpoint(Path(cfg.out))["model"]
    assert all(torch.equal(saved[k], v) for k, v in model.state_dict().items())


def test_a_stack_resumes_like_an_uninterrupted_run(data: Path, tmp_path) -> None:
    whole = train_many([config(data, tmp_path / f"w{s}", s, "epochs=4") for s in (0, 1)])
    cut = [config(data, tmp_path / f"c{s}", s, "epochs=2", "checkpoint_every=1") for s in (0, 1)]
    train_many(cut)
    resumed = train_many([config(data, tmp_path / f"c{s}", s, "epochs=4", "resume=true") for s in (0, 1)])
    assert resumed == whole


def test_elementwise_kernels_treat_an_element_alike_wherever_it_falls() -> None:
    """What StackedAdam relies on: Adam's ops over a stacked (S, ...) weight give each seed's
    slice the bytes the same ops give that slice alone (vectorised block or scalar tail).

    Odd sizes put slice boundaries inside vector blocks; gradients span many magnitudes.
    """
    g = torch.Generator().manual_seed(0)
    shapes = [(50, 6), (50,), (50, 50), (3, 50), (3,), (7, 13), (1,), (33, 17)]
    n_seeds = 5

    def adam(params, grads, exp_avg, exp_avg_sq, t):
        torch._foreach_lerp_(exp_avg, grads, 0.1)
        torch._foreach_mul_(exp_avg_sq, 0.999)
        torch._foreach_addcmul_(exp_avg_sq, grads, grads, 0.001)
        denom = torch._foreach_sqrt(exp_avg_sq)
        torch._foreach_div_(denom, (1 - 0.999**t) ** 0.5)
        torch._foreach_add_(denom, 1e-8)
        torch._foreach_addcdiv_(params, exp_avg, denom, -3e-3 / (1 - 0.9**t))

    whole = [[torch.randn(n_seeds, *s, generator=g) for s in shapes]] + [
        [torch.zeros(n_seeds, *s) for s in shapes] for _ in range(2)
    ]
    sliced = [[t.clone() for t in group] for group in whole]
    for t in range(1, 40):
        grads = [torch.randn(n_seeds, *s, generator=g) * 10.0 ** float(t % 14 - 12) for s in shapes]
        adam(*whole[:1], grads, *whole[1:], t)
        per_seed = [[x[k] for k in range(n_seeds) for x in group] for group in [*sliced, grads]]
        adam(per_seed[0], per_seed[3], per_seed[1], per_seed[2], t)
    for a, b in zip(whole, sliced, strict=True):
        assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("eps", [1e-8, 1e-30], ids=["eps-1e-8", "eps-1e-30"])
def test_stacked_adam_takes_torchs_steps_where_second_moments_vanish(eps: float) -> None:
    """StackedAdam raises second moments below 2^-126 before the root (slow on zeros and
    subnormals, see StackedAdam._sqrt); torch's own Adam must still give the same bits.
    A fifth of the gradients are zero and the rest span 1e-24..1e-1, so second moments
    are zero, subnormal and normal; with eps = 1e-30 the raised root would show in the
    denominator, so the plain root must be taken there."""
    torch.manual_seed(0)
    model = GNN()
    stack = StackedModel([copy.deepcopy(model)])
    ours = StackedAdam(stack, lr=3e-3)
    ours.param_groups[0]["eps"] = eps
    theirs = torch.optim.Adam(model.parameters(), lr=3e-3, eps=eps)
    g = torch.Generator().manual_seed(1)
    params = dict(model.named_parameters())
    scales = {n: 10.0 ** (-24 + 23 * torch.rand(p.shape, generator=g)) for n, p in params.items()}
    live = {n: torch.rand(p.shape, generator=g) > 0.2 for n, p in params.items()}
    for _ in range(4):
        for name, p in params.items():
            p.grad = torch.randn(p.shape, generator=g) * scales[name] * live[name]
            stack.params[name].grad[0].copy_(p.grad)
        theirs.step()
        ours.step()
    second = torch.cat([v.flatten() for v in ours.exp_avg_sq.values()])
    assert (second == 0).sum() > 500
    assert ((second > 0) & (second < torch.finfo(torch.float32).tiny)).sum() > 100
    for name, p in params.items():
        assert torch.equal(stack.params[name][0].detach(), p.detach()), name
    # the last step's denominators too, as torch's single-tensor Adam writes them
    bias_correction2_sqrt = (1 - 0.999**4) ** 0.5
    flat_second = ours._flat[3]
    assert torch.equal(ours._denom, (flat_second.sqrt() / bias_correction2_sqrt).add_(eps))
