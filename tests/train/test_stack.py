"""Seeds trained as one stacked model: a seed's bytes do not depend on its company."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.dataset.tensors import load_dataset
from pantry.train.checkpoint import load_checkpoint, model_from_config
from pantry.train.loop import train_many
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


def tensors(payload: dict) -> dict[str, torch.Tensor]:
    flat = {f"model.{k}": v for k, v in payload["model"].items()}
    for i, entry in payload["optimiser"]["state"].items():
        flat |= {f"adam.{i}.{k}": v for k, v in entry.items()}
    return flat


@pytest.mark.parametrize("model", ["gnn", "mlp"])
def test_a_seed_is_the_same_alone_and_in_a_stack(model: str, data: Path, tmp_path) -> None:
    alone = config(data, tmp_path / "alone", 3, f"model={model}")
    stack = [config(data, tmp_path / f"stack_s{s}", s, f"model={model}") for s in (5, 3, 7)]
    [final_alone] = train_many([alone])
    finals = train_many(stack)
    assert finals[1] == final_alone
    assert finals[0]["seed"] == 5 and finals[0] != final_alone
    a, b = Path(alone.out), Path(stack[1].out)
    assert (a / keys.METRICS_PARQUET).read_bytes() == (b / keys.METRICS_PARQUET).read_bytes()
    ta, tb = tensors(load_checkpoint(a)), tensors(load_checkpoint(b))
    assert ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta)


def test_stacked_training_matches_a_plain_loop(data: Path, tmp_path) -> None:
    """The simplest form: torch's Adam on one model, batches cut with GraphDataset.subset."""
    cfg = config(data, tmp_path / "run", 2, "epochs=2")
    train_many([cfg, config(data, tmp_path / "other", 9, "epochs=2")])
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
