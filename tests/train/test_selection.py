"""Class weights, early stopping and the best checkpoint by validation accuracy, in the
stacked-seed loop: each seed weighs, stops and keeps its best on its own."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch
import torch.nn.functional as F

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.dataset.tensors import load_dataset
from pantry.errors import PantryError
from pantry.train.checkpoint import load_checkpoint, model_from_checkpoint, model_from_config
from pantry.train.loop import seed_losses, train_many
from pantry.train.schedule import class_weights
from pantry.train.split import split_indices
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "n5"
    write_dataset(out, generate_config("n_graphs=150", "seed=6"))
    return out


def config(data: Path, out: Path, seed: int, *overrides: str):
    args = [f"data={data}", f"out={out}", f"seed={seed}", "epochs=3", "progress=false", *overrides]
    return to_schema(compose_config("train", args))


def val_rows(out: str) -> list[dict]:
    rows = pq.read_table(Path(out) / keys.METRICS_PARQUET).to_pylist()
    return [r for r in rows if r["split"] == "val" and r["epoch"] >= 1]


def test_seed_losses_are_torchs_weighted_cross_entropy_per_seed() -> None:
    gen = torch.Generator().manual_seed(0)
    logits = torch.randn(3, 40, 3, generator=gen)
    y = torch.randint(0, 3, (3, 40), generator=gen)
    weights = torch.rand(3, 3, generator=gen) + 0.1
    got = seed_losses(logits, y, weights)
    for s in range(3):
        assert float(got[s]) == pytest.approx(float(F.cross_entropy(logits[s], y[s], weight=weights[s])))
        assert float(seed_losses(logits, y, None)[s]) == pytest.approx(
            float(F.cross_entropy(logits[s], y[s]))
        )


def test_intermediate_smoothing_is_the_soft_label_cross_entropy() -> None:
    """By hand: an intermediate label's loss is -(1 - s) log p(I) - s log p(L); others unchanged."""
    gen = torch.Generator().manual_seed(1)
    logits = torch.randn(2, 30, 3, generator=gen)
    y = torch.randint(0, 3, (2, 30), generator=gen)
    s = 0.2
    logp = logits.log_softmax(dim=-1)
    hand = torch.where(
        y == keys.INTERMEDIATE,
        -(1 - s) * logp[..., keys.INTERMEDIATE] - s * logp[..., keys.LEAVE],
        -logp.gather(-1, y.unsqueeze(-1)).squeeze(-1),
    )
    assert torch.allclose(seed_losses(logits, y, None, s), hand.mean(dim=1))
    weights = torch.rand(2, 3, generator=gen) + 0.1
    w = weights.gather(1, y)
    assert torch.allclose(seed_losses(logits, y, weights, s), (hand * w).sum(1) / w.sum(1))
    assert torch.allclose(seed_losses(logits, y, None, 0.0), seed_losses(logits, y, None))


def test_intermediate_smoothing_caps_the_intermediate_probability_at_one_minus_s() -> None:
    """Minimising the loss of one intermediate and one target node by gradient descent: the
    intermediate's probability goes to 1 - s (its minimiser), the target's towards 1."""
    logits = torch.zeros(1, 2, 3, requires_grad=True)
    y = torch.tensor([[keys.INTERMEDIATE, keys.TARGET]])
    optimiser = torch.optim.Adam([logits], lr=0.05)
    for _ in range(3000):
        optimiser.zero_grad()
        seed_losses(logits, y, None, 0.25).sum().backward()
        optimiser.step()
    p = logits.detach().softmax(dim=-1)[0]
    assert float(p[0, keys.INTERMEDIATE]) == pytest.approx(0.75, abs=2e-3)
    assert float(p[0, keys.LEAVE]) == pytest.approx(0.25, abs=2e-3)
    assert float(p[1, keys.TARGET]) > 0.99


def test_intermediate_smoothing_out_of_range_is_refused() -> None:
    for bad in ("-0.1", "0.5"):
        with pytest.raises((ValueError, PantryError), match="intermediate_smoothing"):
            to_schema(compose_config("train", [f"intermediate_smoothing={bad}"]))


def test_a_class_weighted_run_matches_a_plain_weighted_loop(data: Path, tmp_path) -> None:
    """The simplest form: torch's Adam, F.cross_entropy(weight=...) over the split's labels."""
    cfg = config(data, tmp_path / "run", 4, "epochs=2", "class_weighted=true")
    train_many([cfg, config(data, tmp_path / "other", 8, "epochs=2", "class_weighted=true")])
    dataset = load_dataset(data)
    part = dataset.subset(split_indices(dataset, cfg.split, 0.7, 0.2, seed=4)["train"])
    counts = torch.bincount(part.y, minlength=3).double()
    weight = (counts.sum() / (3 * counts)).float()
    weight = weight / weight.mean()  # inverse frequency, mean 1 (every class is present here)
    assert torch.allclose(weight, class_weights(part.y))
    torch.manual_seed(4)
    model = model_from_config(cfg.model)
    optimiser = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    order_gen = torch.Generator().manual_seed(4)
    for _ in range(2):
        order = torch.randperm(part.n_graphs, generator=order_gen)
        for start in range(0, len(order), cfg.batch_size):
            batch = part.subset(order[start : start + cfg.batch_size])
            logits = model(batch.features(), batch.batch, batch.n_graphs)
            loss = F.cross_entropy(logits, batch.y, weight=weight)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    saved = load_checkpoint(Path(cfg.out))["model"]
    assert all(torch.allclose(saved[k], v, atol=1e-6) for k, v in model.state_dict().items())


def test_the_best_checkpoint_is_the_best_validation_epoch(data: Path, tmp_path) -> None:
    cfg = config(data, tmp_path / "best", 1, "epochs=8", "lr=0.03", "select=best_val")
    [final] = train_many([cfg])
    rows = val_rows(cfg.out)
    assert [r["epoch"] for r in rows] == list(range(1, 9))  # val scored every epoch
    best = max(rows, key=lambda r: (r["accuracy"], -r["epoch"]))  # ties: the earlier epoch
    assert final["selected_epoch"] == best["epoch"] and final["last_epoch"] == 8
    # Score the checkpoint's model on the val split by hand, from the split rule itself.
    payload = load_checkpoint(cfg.out)
    model = model_from_checkpoint(payload)
    dataset = load_dataset(data)
    val = dataset.subset(split_indices(dataset, cfg.split, 0.7, 0.2, seed=1)["val"])
    with torch.no_grad():
        accuracy = float((model(val.features(), val.batch, val.n_graphs).argmax(1) == val.y).double().mean())
    assert accuracy == pytest.approx(best["accuracy"])
    assert json.loads((Path(cfg.out) / keys.METRICS_JSON).read_text())["val_accuracy"] == pytest.approx(
        accuracy
    )
    if best["epoch"] != 8:  # the trained weights are kept beside the best ones, for extending the run
        assert any(
            not torch.equal(payload["model"][k], payload["trained_model"][k]) for k in payload["model"]
        )


def test_each_seed_of_a_stack_stops_on_its_own(data: Path, tmp_path) -> None:
    opts = ("epochs=40", "lr=0.03", "patience=2")
    [alone] = train_many([config(data, tmp_path / "alone", 3, *opts)])
    stack = [config(data, tmp_path / f"stack_s{s}", s, *opts) for s in (5, 3, 7)]
    finals = train_many(stack)
    assert finals[1] == alone
    for cfg, final in zip(stack, finals, strict=True):
        rows = val_rows(cfg.out)
        # stopped two epochs after its best val accuracy, with no better one since
        best = max(rows, key=lambda r: (r["accuracy"], -r["epoch"]))
        assert final["last_epoch"] == rows[-1]["epoch"] == best["epoch"] + 2 < 40
        assert final["selected_epoch"] == final["last_epoch"]  # select=last: the weights it stopped with
    a, b = Path(tmp_path / "alone"), Path(stack[1].out)
    assert (a / keys.METRICS_PARQUET).read_bytes() == (b / keys.METRICS_PARQUET).read_bytes()
    ma, mb = load_checkpoint(a)["model"], load_checkpoint(b)["model"]
    assert all(torch.equal(ma[k], mb[k]) for k in ma)


def test_a_best_val_run_extends_like_an_uninterrupted_one(data: Path, tmp_path) -> None:
    opts = ("lr=0.03", "select=best_val", "checkpoint_every=1")
    [whole] = train_many([config(data, tmp_path / "whole", 2, "epochs=6", *opts)])
    train_many([config(data, tmp_path / "cut", 2, "epochs=3", *opts)])
    [extended] = train_many([config(data, tmp_path / "cut", 2, "epochs=6", "resume=true", *opts)])
    assert extended == whole


def test_selection_without_a_validation_split_is_refused(data: Path, tmp_path) -> None:
    cfg = config(data, tmp_path / "noval", 0, "patience=2", "train_fraction=0.8", "test_fraction=0.2")
    with pytest.raises(PantryError, match="needs a validation split"):
        train_many([cfg])
