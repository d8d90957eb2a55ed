"""What `pantry.cli.fast` keeps of a stage: built once with Hydra, read later without it."""

from __future__ import annotations

from pathlib import Path

from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.object_type import ObjectType
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, MissingMandatoryValue, OmegaConf

from pantry.cli.app import compose_config
from pantry.cli.stage_help import stage_help
from pantry.config import register_configs


def config_tree(node, root, path: str = "") -> dict:
    """{"children": {key: subtree}} for a container, {"value": str | None} for a leaf: the
    keys Hydra's completion lists and the value it offers after `key=` (resolved, booleans
    in lower case, "" for a missing value, None where it would find nothing)."""
    if OmegaConf.is_config(node) and node._is_none():
        return {"children": {}}  # a container set to null (hydra.sweeper.params): nothing under it
    if isinstance(node, DictConfig):
        items = [(str(k), v) for k, v in node.items_ex(resolve=False)]
    elif isinstance(node, ListConfig):
        items = [(str(i), node._get_node(i)) for i in range(len(node))]
    else:
        items = None
    if items is not None:
        children = {}
        for key, value in items:
            full = f"{path}.{key}" if path else key
            children[key] = config_tree(value if OmegaConf.is_config(value) else None, root, full)
        return {"children": children}
    try:
        value = OmegaConf.select(root, path, throw_on_missing=True)
    except MissingMandatoryValue:
        value = ""
    except Exception:  # an interpolation that resolves only inside a running job
        return {"value": None}
    if value is None or OmegaConf.is_config(value):
        return {"value": None}
    return {"value": str(value).lower() if isinstance(value, bool) else str(value)}


def group_tree(loader, stage: str) -> dict[str, list[list[str]]]:
    """group path ("" for the root) -> [its config options, its sub-groups], as Hydra lists them."""
    tree: dict[str, list[list[str]]] = {}

    def walk(group: str) -> None:
        options = loader.get_group_options(group, ObjectType.CONFIG, config_name=stage, overrides=[])
        subs = loader.get_group_options(group, ObjectType.GROUP, config_name=stage, overrides=[])
        tree[group] = [list(options), list(subs)]
        for sub in subs:
            walk(f"{group}/{sub}" if group else sub)

    walk("")
    return tree


def build_snapshot(stage: str, config_dir: Path, summary: str) -> dict:
    """The stage's help text, group tree and composed config (as completion sees it)."""
    unresolved = compose_config(stage, [], resolve=False)
    help_text = stage_help(config_dir, stage, summary, OmegaConf.to_yaml(unresolved))
    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(str(config_dir), version_base="1.3"):
            loader = GlobalHydra.instance().config_loader()
            groups = group_tree(loader, stage)
            cfg = loader.load_configuration(config_name=stage, overrides=[], run_mode=RunMode.RUN)
            config = config_tree(cfg, cfg)
    finally:
        GlobalHydra.instance().clear()
    return {"summary": summary, "help": help_text, "groups": groups, "config": config}
