"""`pantry <stage> --help`: the stage's purpose, its config groups and its config.

Hydra's own help lists every group under `conf/` for every stage (`experiment`
and `profile` under `generate`, say). This help lists only the groups a stage's
root config selects, with their options, and prints the config as the stage
would compose it before interpolations are resolved; `--cfg job --resolve`
prints it resolved.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

# Entries of a defaults list that are not user-facing groups.
HIDDEN_GROUPS = {"hydra"}


def stage_groups(config_dir: Path, stage: str) -> list[str]:
    """The config groups the root config of `stage` selects, nested groups included."""
    root = OmegaConf.load(config_dir / f"{stage}.yaml")
    groups = []
    for entry in root.get("defaults", []):
        if not isinstance(entry, str) and len(entry) == 1:
            name = next(iter(entry)).replace("optional ", "").replace("override ", "").strip("/ ")
            if name not in HIDDEN_GROUPS and (config_dir / name).is_dir():
                groups.append(name)
    nested = [
        f"{group}/{sub.name}"
        for group in groups
        for sub in sorted((config_dir / group).iterdir())
        if sub.is_dir() and any(sub.glob("*.yaml"))
    ]
    return groups + nested


def group_options(config_dir: Path, group: str) -> list[str]:
    return sorted(path.stem for path in (config_dir / group).glob("*.yaml"))


def stage_example(config_dir: Path, stage: str) -> str:
    """The example command that opens the stage's root config (its first comment line)."""
    first = (config_dir / f"{stage}.yaml").read_text().splitlines()[:1]
    return first[0].lstrip("# ").strip() if first and first[0].startswith("#") else f"pantry {stage}"


def stage_help(config_dir: Path, stage: str, summary: str, config_yaml: str) -> str:
    lines = [
        f"pantry {stage}: {summary}",
        "",
        f"usage: pantry {stage} [key=value ...] [group=option ...]   (-m: a sweep over a=1,2,3)",
        f"example: {stage_example(config_dir, stage)}",
        "",
    ]
    groups = stage_groups(config_dir, stage)
    if groups:
        width = max(map(len, groups))
        lines.append("config groups (group=option):")
        lines += [f"  {g:<{width}}  {', '.join(group_options(config_dir, g))}" for g in groups]
        lines.append("")
    lines += [
        f"config (`pantry {stage} --cfg job --resolve` prints it with interpolations resolved;",
        "`--hydra-help` shows Hydra's own flags):",
        "",
        config_yaml.rstrip(),
    ]
    return "\n".join(lines)
