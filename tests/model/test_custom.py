"""Your own network through `model._target_`: the config rules, the PyG adapter against PyG's
own batching of `to_pyg` graphs, and the one-line errors a user meets."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch
from torch import nn

from pantry.cli.app import compose_config, to_schema
from pantry.dataset import to_pyg, write_dataset
from pantry.errors import PantryError
from pantry.model.custom import FromPyG, build_custom, complete_batch_edges
from tests.conftest import generate_config

pyg_data = pytest.importorskip("torch_geometric.data")
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(autouse=True)
def user_module_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))  # as PYTHONPATH=examples would
    yield
    sys.modules.pop("my_models", None)


@pytest.fixture(scope="module")
def mixed_graphs(tmp_path_factory) -> list:
    """PyG graphs of 2 and 4 objects, interleaved, as to_pyg gives them."""
    root = tmp_path_factory.mktemp("custom")
    graphs = []
    for n in (2, 4):
        write_dataset(root / f"n{n}", generate_config("n_graphs=6", "seed=3", f"n_objects={n}"))
        graphs.append(to_pyg(root / f"n{n}"))
    return [g for pair in zip(*graphs) for g in pair]


def test_adapter_edges_are_pygs_batch_of_to_pyg_graphs(mixed_graphs) -> None:
    batch = pyg_data.Batch.from_data_list(mixed_graphs)
    assert torch.equal(complete_batch_edges(batch.batch), batch.edge_index)


def test_a_gatv2_model_through_the_adapter_is_the_model_on_pygs_batch(mixed_graphs) -> None:
    from my_models import GATv2Planner

    torch.manual_seed(0)
    net = GATv2Planner(in_features=6, n_classes=3, hidden=8)
    batch = pyg_data.Batch.from_data_list(mixed_graphs)
    expected = net(batch.x, batch.edge_index, batch.batch)
    got = FromPyG(net)(batch.x, batch.batch, batch.num_graphs)
    assert torch.equal(got, expected)


def test_target_composes_named_after_its_class_with_args() -> None:
    cfg = compose_config("train", ["model._target_=my_models.GATv2Planner", "+model.args.hidden=8"])
    config = to_schema(cfg)
    assert config.model.name == "gatv2planner"
    assert config.out == "runs/gatv2planner_s0"
    model = build_custom(config.model._target_, config.model.args, config.model.in_features)
    assert isinstance(model, FromPyG)  # its forward takes edge_index
    assert model.net.conv1.in_channels == 6 and model.net.conv1.out_channels == 8
    assert model.net.head.out_features == 3  # n_classes handed in: the constructor names it


def test_a_chosen_name_is_kept_and_include_sizes_widens_the_input() -> None:
    cfg = compose_config(
        "train", ["model._target_=my_models.DeepSet", "model.name=mine", "model.include_sizes=true"]
    )
    config = to_schema(cfg)
    assert (config.model.name, config.out) == ("mine", "runs/mine_s0")
    model = build_custom(config.model._target_, config.model.args, config.model.in_features)
    assert model.phi[0].in_features == 9


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["model._target_=my_models.Nope"], "module 'my_models' has no 'Nope'"),
        (["model._target_=no_such_package.Net"], "cannot import 'no_such_package'"),
        (["model._target_=Net"], "expected package.module.ClassName"),
        (["model._target_=my_models.DeepSet", "+model.args.width=3"], "unexpected keyword argument 'width'"),
        (["+model.args.hidden=3"], "model.args needs model._target_"),
    ],
)
def test_bad_targets_fail_in_one_line(overrides, message) -> None:
    with pytest.raises(PantryError) as err:
        config = to_schema(compose_config("train", overrides))
        build_custom(config.model._target_, config.model.args, config.model.in_features)
    assert message in str(err.value) and "\n" not in str(err.value)


class PerScene(nn.Module):
    """Wrong: one row per scene, not per object."""

    def __init__(self) -> None:
        super().__init__()
        self.lin = nn.Linear(6, 3)

    def forward(self, x, batch, n_graphs):
        return torch.zeros(n_graphs, 6).index_add_(0, batch, x) @ self.lin.weight.T


def test_a_forward_of_the_wrong_shape_is_refused_before_training() -> None:
    with pytest.raises(PantryError, match=r"forward must return \(N, 3\) float logits .* got \(2, 3\)"):
        build_custom(f"{__name__}.PerScene", {}, 6)
