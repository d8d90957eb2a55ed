"""Run a Hydra-configured stage from the `pantry` console script.

Hydra's `config_path` is resolved relative to the calling Python module, which
breaks for a top-level `conf/` once the app starts from a console-script entry
point. So the config folder is located here, explicitly, and handed to Hydra as
an absolute path. A plain run composes the config with Hydra's compose API (so
every config mistake becomes one line); `-m`, `--help`, `--cfg` and the other
Hydra flags go through `hydra.main` unchanged.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable

import hydra
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from pantry.config import (  # noqa: F401 (CONFIG_DIR_ENV re-exported)
    CONFIG_DIR_ENV,
    find_config_dir,
    name_custom_model,
    register_configs,
)
from pantry.errors import PantryError
from pantry.progress import prefix_lines
from pantry.provenance import record_invocation

# Flags that need Hydra's own command line (sweeps, help, config printing).
HYDRA_FLAGS = {
    "-m",
    "--multirun",
    "-h",
    "--help",
    "--hydra-help",
    "-c",
    "--cfg",
    "--info",
    "-p",
    "--package",
    "--resolve",
    "--shell-completion",
    "-sc",
    "--version",
}


def _one_line(err: BaseException) -> str:
    """An exception and its cause as one line, the way the command line reports them."""
    parts = []
    while err is not None and len(parts) < 3:
        text = str(err).strip().splitlines()
        if text and text[0] not in parts and "$" not in text[0]:  # skip OmegaConf's templates
            parts.append(text[0].rstrip("."))
        err = err.__cause__ or err.__context__
    return ": ".join(parts)


def compose_config(stage: str, overrides: list[str], resolve: bool = True) -> DictConfig:
    """The config of `stage` with `overrides`, as the command line would build it.

    Resolved unless `resolve=False` (the help shows interpolations as written).
    """
    check_overrides(overrides)
    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(str(find_config_dir()), version_base="1.3"):
            cfg = compose(stage, overrides=overrides)
        name_custom_model(cfg)
        if resolve:
            OmegaConf.resolve(cfg)
    except (OmegaConfBaseException, hydra.errors.HydraException, ValueError) as err:
        from pantry.cli.suggest import missing_option, unknown_key

        line = _one_line(err)
        raise PantryError(missing_option(err) or unknown_key(line, stage) or line) from None
    finally:
        GlobalHydra.instance().clear()
    return cfg


FLAGS_WITH_VALUE = {"-c", "--cfg", "-p", "--package", "-cp", "--config-path", "-cn", "--config-name",
                    "-cd", "--config-dir", "-sc", "--shell-completion"}  # fmt: skip
MULTIRUN_FLAGS = {"-m", "--multirun"}
HELP_FLAGS = {"-h", "--help"}
INFO_TOPICS = {"all", "config", "defaults", "defaults-tree", "plugins", "searchpath"}
CHECKED_SWEEP_VALUES = 20  # each value of a sweep this short is checked; longer sweeps: the first


def job_overrides(argv: list[str]) -> list[list[str]]:
    """Override lists that cover every value of every sweep in `argv` (Hydra flags dropped).

    The first list is the sweep's first job; each further one changes one sweep to
    another of its values, so every value is composed once without the full product.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    plain = plain_overrides(argv)
    if plain and plain[0] in INFO_TOPICS and "--info" in argv:
        plain = plain[1:]  # `--info defaults`: a topic, not an override
    try:
        parsed = OverridesParser.create().parse_overrides(plain)
    except hydra.errors.HydraException as err:
        raise PantryError(_one_line(err)) from None
    base: list[str] = []
    sweeps: list[tuple[int, list[str]]] = []
    for override in parsed:
        if override.is_hydra_override():
            continue  # launcher and sweeper settings: Hydra's own config, not the stage's
        if not override.is_sweep_override():
            base.append(override.input_line)
            continue
        values = list(override.sweep_string_iterator())
        if not values:
            raise PantryError(f"sweep {override.input_line!r} has no values")
        key = override.get_key_element()
        sweeps.append((len(base), [f"{key}={v}" for v in values[:CHECKED_SWEEP_VALUES]]))
        base.append(f"{key}={values[0]}")
    jobs = [base]
    for position, options in sweeps:
        jobs += [base[:position] + [option] + base[position + 1 :] for option in options[1:]]
    return jobs


def to_schema(cfg: DictConfig):
    """The typed dataclass for `cfg`, running every `__post_init__` check."""
    try:
        name_custom_model(cfg)  # a sweep's job arrives straight from Hydra
        typed = OmegaConf.to_object(cfg)
    except (OmegaConfBaseException, ValueError) as err:
        raise PantryError(_one_line(err)) from None
    unknown = unknown_keys(cfg, typed)
    if unknown:
        raise PantryError(
            f"unknown key {unknown[0]!r}: this stage has no such setting (a typo, or a key of "
            "another stage?); `pantry <stage> --help` lists them"
        )
    return typed


def unknown_keys(cfg: DictConfig, typed: object, prefix: str = "") -> list[str]:
    """Keys of `cfg` that no field of the dataclass `typed` takes (`+foo=1` adds one that
    `OmegaConf.to_object` would silently drop); free-form dict fields take any key."""
    if not dataclasses.is_dataclass(typed):
        return []
    fields = {f.name for f in dataclasses.fields(typed)}
    found = []
    for key in cfg:
        if key == "hydra":
            continue
        if key not in fields:
            found.append(f"{prefix}{key}")
            continue
        value = cfg._get_node(key)
        if isinstance(value, DictConfig) and dataclasses.is_dataclass(getattr(typed, str(key))):
            found += unknown_keys(value, getattr(typed, str(key)), f"{prefix}{key}.")
    return found


def check_overrides(overrides: list[str]) -> None:
    """Refuse overrides that Hydra accepts and then ignores: `key={}` merges an empty dict
    into the existing one and changes nothing (world.objects={} keeps the catalog)."""
    for override in overrides:
        key, sep, value = override.partition("=")
        if sep and value.strip() in ("{}", "{ }") and not key.startswith("~"):
            raise PantryError(
                f"{key.lstrip('+')}={value.strip()} changes nothing (Hydra merges an empty mapping "
                "into the one there): give the entries, or pick another option of the group"
            )


def plain_overrides(argv: list[str]) -> list[str]:
    """The key=value / group=option arguments of `argv`, Hydra's flags and their values dropped."""
    plain, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in FLAGS_WITH_VALUE:
            skip = True
        elif not arg.startswith("-"):
            plain.append(arg)
    return plain


def print_stage_help(stage: str, argv: list[str], summary: str) -> None:
    from pantry.cli.stage_help import stage_help

    cfg = compose_config(stage, plain_overrides(argv), resolve=False)
    config_dir = find_config_dir()
    print(stage_help(config_dir, stage, summary, OmegaConf.to_yaml(cfg)))


def run_stage(stage: str, argv: list[str], task: Callable[[DictConfig], None], summary: str = "") -> int:
    """Run `task` on the config of `stage` built from `argv` (Hydra overrides and flags)."""
    if not any(arg.split("=")[0] in HYDRA_FLAGS for arg in argv):
        record_invocation(stage, argv)
        task(compose_config(stage, argv))
        return 0
    if any(arg in HELP_FLAGS for arg in argv):
        print_stage_help(stage, argv, summary)
        return 0
    # Check every value of a sweep (or the config that --cfg prints) here, so that a bad
    # value gets our one-line error rather than Hydra's multi-line report after some jobs ran.
    jobs = job_overrides(argv)
    if any(arg in MULTIRUN_FLAGS for arg in argv):
        from pantry.cli.sweep import MAX_CHECKED_JOBS, refuse_shared_outputs, sweep_jobs

        every_job = sweep_jobs(str(find_config_dir()), stage, plain_overrides(argv))
        # a small sweep is checked job by job; a large one on a set that covers every value
        jobs = every_job if len(every_job) <= MAX_CHECKED_JOBS else jobs
        configs = [compose_config(stage, overrides) for overrides in jobs]
        refuse_shared_outputs(jobs, configs)
    else:
        configs = [compose_config(stage, overrides) for overrides in jobs]
    for cfg in configs:
        to_schema(cfg)
    register_configs()

    @hydra.main(config_path=str(find_config_dir()), config_name=stage, version_base="1.3")
    def hydra_app(cfg: DictConfig) -> None:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hydra_cfg = HydraConfig.get()
        if hydra_cfg.mode == RunMode.MULTIRUN:  # jobs may run side by side: tag their lines
            prefix_lines(f"[job {hydra_cfg.job.num}] ")
        # One job of a sweep records its own overrides (seed=3), not the sweep's (seed=0,1,2,3).
        record_invocation(stage, list(hydra_cfg.overrides.task))
        try:
            task(cfg)
        except PantryError as err:
            print(f"pantry {stage}: error: {err}", file=sys.stderr)
            sys.exit(2)

    saved = sys.argv
    # Hydra's completion script registers itself for the basename of argv[0].
    completing = any(arg in ("-sc", "--shell-completion") for arg in argv)
    sys.argv = ["pantry" if completing else f"pantry {stage}", *argv]
    try:
        hydra_app()
    finally:
        sys.argv = saved
    finish = getattr(task, "finish", None)
    if finish is not None:  # a stage that collects a sweep's jobs runs them now (train: one stack)
        finish()
    return 0
