"""Every stage root, config group option and experiment composes and passes its schema checks."""

from __future__ import annotations

from pathlib import Path

import pytest

from pantry.cli.app import compose_config, to_schema
from pantry.config import STAGE_SCHEMAS

CONF = Path(__file__).resolve().parents[1] / "conf"


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


CASES = [(stage, []) for stage in STAGE_SCHEMAS]
CASES += [("generate", [f"world/objects={o}"]) for o in options("world/objects")]
CASES += [("generate", [f"expert={o}"]) for o in options("expert")]
CASES += [("train", [f"model={o}"]) for o in options("model")]
CASES += [("train", [f"experiment={o}"]) for o in options("experiment")]
CASES += [("reproduce", [f"profile={o}"]) for o in options("profile")]
if (CONF / "policy").is_dir() and "rollout" in STAGE_SCHEMAS:
    CASES += [("rollout", [f"policy={o}", "run=runs/gnn_s0"]) for o in options("policy")]


@pytest.mark.parametrize(("stage", "overrides"), CASES, ids=[f"{s}:{' '.join(o)}" for s, o in CASES])
def test_config_composes_and_instantiates(stage: str, overrides: list[str]) -> None:
    typed = to_schema(compose_config(stage, overrides))
    assert isinstance(typed, STAGE_SCHEMAS[stage])


def test_every_root_config_has_a_schema() -> None:
    roots = {p.stem for p in CONF.glob("*.yaml")} - {"dvc_params"}  # DVC's root (dvc.yaml), not a stage
    assert roots == set(STAGE_SCHEMAS), "each conf/<stage>.yaml needs its dataclass in STAGE_SCHEMAS"


def test_experiments_sweep_the_papers_grid() -> None:
    fig6 = compose_config("train", ["experiment=paper_fig6"])
    assert fig6.out == "runs/paper_fig6/gnn_s0" and fig6.lr == pytest.approx(3e-3)
    fig5 = compose_config("train", ["experiment=paper_fig5"])
    assert list(fig5.evaluate.n_objects) == list(range(1, 16)) and fig5.model.name == "gnn"


def test_the_slurm_launcher_config_extends_submitit_slurm() -> None:
    """conf/hydra/launcher/slurm.yaml composes onto the installed submitit plugin's launcher."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from pantry.cli.app import find_config_dir, register_configs

    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(str(find_config_dir()), version_base="1.3"):
            cfg = compose("train", overrides=["hydra/launcher=slurm"], return_hydra_config=True)
    finally:
        GlobalHydra.instance().clear()
    launcher = cfg.hydra.launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert launcher.signal_delay_s == 120  # the plugin's own default, under pantry's sizes
    assert launcher.max_num_timeout == 3 and launcher.partition is None


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("executor=slurm", r"executor must be one of \('local', 'ray'\), got 'slurm'"),
        ("ray_retries=-1", "ray_retries must be >= 0"),
    ],
)
def test_a_bad_reproduce_executor_is_one_line(override: str, message: str) -> None:
    from pantry.errors import PantryError

    with pytest.raises(PantryError, match=message) as err:
        to_schema(compose_config("reproduce", ["profile=smoke", override]))
    assert "\n" not in str(err.value)
