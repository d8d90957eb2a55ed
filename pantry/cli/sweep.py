"""The jobs of a `-m` sweep, worked out before the first job runs.

Hydra's basic sweeper takes the product of the sweeps on the command line and
the ones a config declares under `hydra.sweeper.params` (the experiment overlays
do: `seed: range(10)`), the command line winning for a key both name. Knowing the
jobs up front lets the command line refuse a sweep whose jobs would all write to
one `out` folder, instead of failing at job 2 after job 1 has run.
"""

from __future__ import annotations

import itertools
import os

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf

from pantry.config import register_configs
from pantry.errors import PantryError

MAX_CHECKED_JOBS = 64  # composing a job costs tens of ms; larger sweeps are checked on a covering set


def declared_sweeps(config_dir: str, stage: str, overrides: list[str]) -> dict[str, str]:
    """`hydra.sweeper.params` of the config that `overrides` select (e.g. an experiment overlay)."""
    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir, version_base="1.3"):
            cfg = compose(stage, overrides=overrides, return_hydra_config=True)
    except HydraException:
        return {}  # the caller's own compose reports the problem in one line
    finally:
        GlobalHydra.instance().clear()
    params = OmegaConf.select(cfg, "hydra.sweeper.params", default=None)
    if not params:
        return {}
    return {str(k): str(v) for k, v in OmegaConf.to_container(params, resolve=False).items()}


def product_jobs(base: list[str], sweeps: list[str]) -> list[list[str]]:
    """Every job of the sweep: the product of `sweeps` (key=a,b,... strings) added to `base`."""
    parser = OverridesParser.create()
    choices = []
    for override in parser.parse_overrides(sweeps):
        key = override.get_key_element()
        if override.is_sweep_override():
            choices.append([f"{key}={value}" for value in override.sweep_string_iterator()])
        else:
            choices.append([override.input_line])
    return [base + list(job) for job in itertools.product(*choices)]


def sweep_jobs(config_dir: str, stage: str, plain: list[str]) -> list[list[str]]:
    """Every job's overrides for `pantry <stage> -m <plain...>` (Hydra's own overrides dropped)."""
    parser = OverridesParser.create()
    try:
        parsed = [o for o in parser.parse_overrides(plain) if not o.is_hydra_override()]
    except HydraException as err:
        raise PantryError(str(err).splitlines()[0]) from None
    base = [o.input_line for o in parsed if not o.is_sweep_override()]
    cli_sweeps = {o.get_key_element(): o.input_line for o in parsed if o.is_sweep_override()}
    declared = declared_sweeps(config_dir, stage, base)
    sweeps = [f"{key}={value}" for key, value in declared.items() if key not in cli_sweeps and
              not any(b.split("=", 1)[0].lstrip("+~") == key for b in base)]  # fmt: skip
    return product_jobs(base, sweeps + list(cli_sweeps.values()))


def refuse_shared_outputs(jobs: list[list[str]], configs: list[DictConfig]) -> None:
    """Raise if two jobs of a sweep (their overrides and composed configs) share an `out` folder."""
    seen: dict[str, list[str]] = {}
    for overrides, cfg in zip(jobs, configs, strict=True):
        if "out" not in cfg:
            continue
        out = os.path.normpath(os.path.abspath(str(cfg.out)))
        if out in seen:
            first, second = " ".join(seen[out]) or "(no overrides)", " ".join(overrides)
            raise PantryError(
                f"the sweep's jobs [{first}] and [{second}] would both write to {str(cfg.out)!r}; "
                "make `out` depend on the swept keys (e.g. out=runs/x_s${seed})"
            )
        seen[out] = overrides
