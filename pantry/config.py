"""Typed config schemas for every stage, registered with Hydra's ConfigStore.

The YAML files under `conf/` fill these in; Hydra checks types on every override
and `OmegaConf.to_object` runs the `__post_init__` checks, so a bad value fails
before any work starts, with a message that names it.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from pantry.errors import PantryError
from pantry.keys import WORLD_FEATURES
from pantry.paths import CONFIG_DIR_ENV, find_config_dir  # noqa: F401 (re-exported: they live where the fast CLI reads them)
from pantry.progress import progress_mode


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


# Upper bounds, from memory and time: past them a run would fail on an allocation (or
# never end) long after it started; here it fails at once with the limit named.
MAX_OBJECTS = 1000  # objects per scene
MAX_NODE_ROWS = 50_000_000  # n_graphs x n_objects: ~60 bytes a row, about 3 GiB while generating
MAX_EPISODES = 1_000_000  # rollout episodes: results and the MCAP log grow with each
MAX_GRID_CELLS = 4_000_000  # intermediate-pose scan per move: the table at grid_step resolution
MAX_HIDDEN = 8192  # a hidden x hidden float32 layer is 256 MiB
MAX_LAYERS = 64
MAX_EPOCHS = 1_000_000
MAX_LR = 10.0  # Adam steps of more than this move every weight past any useful value: a typo
# torch starts `threads` OS threads per pool; a machine refuses a few thousand (a segfault in
# torch), and more threads than cores never helps these small graphs.
MAX_THREADS = 256
STREAM_ABOVE_BYTES = 256 << 20  # train stream=auto: datasets larger on disk are read in batches
MAX_SEEDS = 1000


def _finite(config: object, prefix: str = "") -> None:
    """Every float field (and float in a list or dict field) of `config` is a finite number."""

    def check(name: str, value: object) -> None:
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{prefix}{name} must be a finite number, got {value!r}")
        if isinstance(value, (list, tuple)):
            for item in value:
                check(name, item)
        if isinstance(value, dict):
            for key, item in value.items():
                check(f"{name}.{key}", item)

    for f in dataclasses.fields(config):
        check(f.name, getattr(config, f.name))


def _node_rows(n_graphs: int, n_objects: int, what: str) -> None:
    _require(
        n_graphs * n_objects <= MAX_NODE_ROWS,
        f"{what}: {n_graphs} graphs x {n_objects} objects = {n_graphs * n_objects} node rows, more than "
        f"the limit of {MAX_NODE_ROWS} (about 3 GiB in memory); generate several smaller datasets",
    )


# The simulated Franka's grip (pantry.sim.panda, pantry.sim.arm): the force each finger presses
# with, and the friction of its pads (PyBullet multiplies it with the box's `sim.friction`).
FINGER_FORCE = 40.0  # N per finger (the Franka's continuous grasp force is 70 N)
FINGER_FRICTION = 1.0  # the stock URDF's finger friction
GRIP_SAFETY = 2.0  # the friction grip must hold this many times the heaviest box's weight
# The arm takes a box across a side only if each finger can open this much wider than half of
# it: to let go. A box yawed a degree or two in the grip spans more than its width (a pudding box
# taken across its 110 mm side, fingers able to open 5 mm a side, stayed wedged and rode away).
FINGER_CLEARANCE = 0.006


def check_gripper(sim: SimConfig, objects: dict) -> None:
    """Refuse a gripper that can never take some box of the catalog (executor=arm).

    The Franka is a parallel gripper holding by friction: closing is never the problem
    (the fingers shut to zero, narrower than any box), opening is. Each box must fit
    between the open fingers across its narrower side, and the friction of two pads
    pressing with FINGER_FORCE must carry its weight with GRIP_SAFETY to spare.
    """
    for name, size in objects.items():
        narrow = min(float(size[0]), float(size[1]))
        _require(
            narrow / 2 + FINGER_CLEARANCE <= sim.finger_stroke,
            f"sim.finger_stroke={sim.finger_stroke} m per finger opens {2 * sim.finger_stroke:.3f} m, "
            f"too narrow for {name} ({narrow:.3f} m across its narrower side, plus "
            f"{1000 * FINGER_CLEARANCE:.0f} mm a finger to let go): the arm could never take it",
        )
    grip = 2 * FINGER_FORCE * FINGER_FRICTION * sim.friction
    heaviest = max(objects, key=lambda k: math.prod(float(v) for v in objects[k]))
    weight = sim.density * math.prod(float(v) for v in objects[heaviest]) * sim.gravity
    _require(
        grip >= GRIP_SAFETY * weight,
        f"sim.friction={sim.friction} with sim.density={sim.density}: two fingers pressing "
        f"{FINGER_FORCE:.0f} N hold {grip:.1f} N by friction, less than {GRIP_SAFETY:.0f} x the "
        f"{weight:.1f} N of {heaviest}: the arm could not lift it",
    )


def check_grid(world: WorldConfig, expert: ExpertConfig) -> None:
    """The expert's scan for intermediate poses stays within MAX_GRID_CELLS cells per move."""
    cells = (world.width / expert.grid_step) * ((world.depth + world.staging_depth) / expert.grid_step)
    _require(
        cells <= MAX_GRID_CELLS,
        f"expert.grid_step={expert.grid_step!r} scans {cells:.3g} candidate poses per move on this "
        f"table, more than the limit of {MAX_GRID_CELLS}; use grid_step >= "
        f"{((world.width * (world.depth + world.staging_depth)) / MAX_GRID_CELLS) ** 0.5:.2g}",
    )


@dataclass
class WorldConfig:
    """The table, the object catalog and the scene sampler (DESIGN.md section 2)."""

    width: float = 0.8  # work area x extent, metres
    depth: float = 0.6  # work area y extent
    staging_depth: float = 0.3  # strip behind the work area for intermediate placements
    min_gap: float = 0.01  # sampled table poses keep this gap to their neighbours
    gripper_clearance: float = 0.03  # a side closer than this to a neighbour is blocked
    p_stack: float = 0.35  # chance that a sampled object tries to go on top of another
    max_levels: int = 3  # stacks never get taller than this many objects
    max_attempts: int = 1000  # placement tries per object before the table counts as full
    # 0: the work area is fixed. k > 0: scenes of more than k objects get a work area whose
    # width and depth grow by sqrt(n / k), so that every object has the room it has at k
    # (world=table_large), and 20, 30, 50 or 100 objects sample as easily as k do.
    grow_from: int = 0
    # object type -> (sx, sy, sz) in metres; filled from conf/world/objects/*.yaml
    objects: dict[str, list[float]] = field(default_factory=dict)

    def sized_for(self, n_objects: int) -> WorldConfig:
        """This world for scenes of `n_objects`: itself, or with the grown work area."""
        if self.grow_from <= 0 or n_objects <= self.grow_from:
            return self
        scale = (n_objects / self.grow_from) ** 0.5
        return dataclasses.replace(self, width=self.width * scale, depth=self.depth * scale, grow_from=0)

    def __post_init__(self) -> None:
        _finite(self, "world.")
        for name in ("width", "depth", "staging_depth"):
            value = getattr(self, name)
            _require(value > 0, f"world.{name} must be > 0 metres, got {value!r}")
        _require(self.min_gap >= 0, f"world.min_gap must be >= 0, got {self.min_gap!r}")
        _require(
            self.gripper_clearance >= 0,
            f"world.gripper_clearance must be >= 0, got {self.gripper_clearance!r}",
        )
        _require(0 <= self.p_stack <= 1, f"world.p_stack must be in [0, 1], got {self.p_stack!r}")
        _require(self.max_levels >= 1, f"world.max_levels must be >= 1, got {self.max_levels!r}")
        _require(self.max_attempts >= 1, f"world.max_attempts must be >= 1, got {self.max_attempts!r}")
        _require(self.grow_from >= 0, f"world.grow_from must be >= 0, got {self.grow_from!r}")
        for name, size in self.objects.items():
            _require(
                len(size) == 3 and all(s > 0 for s in size),
                f"object {name!r} must have three sizes > 0 metres (x, y, z), got {list(size)!r}",
            )
            _require(
                size[0] <= self.width and size[1] <= self.depth,
                f"object {name!r} with footprint {size[0]} x {size[1]} does not fit "
                f"the {self.width} x {self.depth} work area",
            )


@dataclass
class ExpertConfig:
    """How the expert chooses intermediate poses (DESIGN.md section 3)."""

    intermediate: str = "staging"  # 'staging' (the paper) or 'nearest_free' (its future work)
    grid_step: float = 0.01  # resolution of the scan for intermediate poses, metres

    def __post_init__(self) -> None:
        _finite(self, "expert.")
        choices = ("staging", "nearest_free")
        _require(
            self.intermediate in choices,
            f"expert.intermediate must be one of {choices}, got {self.intermediate!r}",
        )
        _require(self.grid_step > 0, f"expert.grid_step must be > 0, got {self.grid_step!r}")


@dataclass
class GenerateConfig:
    """`pantry generate`: scenes and expert labels into a Parquet dataset."""

    n_objects: int = 5  # the paper's training scenes hold five objects
    n_graphs: int = 1000  # the paper: about 1000 states per dataset
    seed: int = 0
    out: str = "datasets/n5_s0"
    overwrite: bool = False  # replace an existing dataset made with another config
    progress: str = "auto"  # auto: a bar on a terminal, plain lines in a log; true | false
    max_drop_fraction: float = 0.1  # more dropped scenes than this means the table is too crowded
    # The dataset is made of blocks of this many states, each from its own random stream: the
    # unit of worker processes and shards (a paper-sized dataset is one block).
    block_size: int = 1000
    workers: int = 1  # processes generating blocks side by side; the bytes do not depend on it
    shard: int = 0  # write only shard `shard` of `num_shards` (contiguous runs of blocks)
    num_shards: int = 1
    world: WorldConfig = field(default_factory=WorldConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)

    def __post_init__(self) -> None:
        self.progress = progress_mode(self.progress)
        _finite(self, "")
        _require(self.n_objects >= 1, f"n_objects must be >= 1, got {self.n_objects!r}")
        _require(self.n_objects <= MAX_OBJECTS, f"n_objects must be <= {MAX_OBJECTS}, got {self.n_objects!r}")
        _require(self.n_graphs >= 1, f"n_graphs must be >= 1, got {self.n_graphs!r}")
        _node_rows(self.n_graphs, self.n_objects, "n_graphs")
        check_grid(self.world, self.expert)
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed!r}")
        _require(bool(self.out), "out must name a folder, got an empty string")
        _require(
            len(self.world.objects) > 0, "world.objects is empty: pick a catalog, e.g. world/objects=ycb"
        )
        _require(
            0 <= self.max_drop_fraction <= 1,
            f"max_drop_fraction must be in [0, 1], got {self.max_drop_fraction!r}",
        )
        _require(self.block_size >= 1, f"block_size must be >= 1, got {self.block_size!r}")
        _require(self.workers >= 1, f"workers must be >= 1, got {self.workers!r}")
        blocks = -(-self.n_graphs // max(1, self.block_size))
        _require(
            1 <= self.num_shards <= blocks,
            f"num_shards must be between 1 and the dataset's {blocks} blocks (n_graphs / block_size), "
            f"got {self.num_shards!r}",
        )
        _require(
            0 <= self.shard < self.num_shards,
            f"shard must be in [0, num_shards={self.num_shards}), got {self.shard!r}",
        )


@dataclass
class MergeConfig:
    """`pantry merge`: the shards of one dataset into the dataset generated in one go."""

    shards: list[str] = field(default_factory=list)  # every shard folder of the dataset, any order
    out: str = ""
    overwrite: bool = False  # replace a pantry dataset already at `out`

    def __post_init__(self) -> None:
        _require(len(self.shards) > 0, "shards must name the shard folders, e.g. shards=[d/0,d/1]")
        _require(bool(self.out), "out must name a folder, got an empty string")


GIVEN_PREDICATES = "given the world's predicates"  # relations computed by the world's own rules
LEARNS_FROM_GEOMETRY = "learns from geometry"  # poses, goals, sizes (and world constants) only
NO_INPUT = "sees no input"  # the baseline: zeros, the label frequencies alone


@dataclass(frozen=True)
class ModelFacts:
    """What a model is handed, and which world it can serve: one record per model, read by
    train, evaluate, rollout (:func:`check_world`) and by every report and doc table."""

    sees: str  # GIVEN_PREDICATES, LEARNS_FROM_GEOMETRY or NO_INPUT
    # (model key, world key) pairs: a world constant built into the model as a hyperparameter,
    # so it agrees with the expert's labels only in worlds with that value
    fixed_world: tuple[tuple[str, str], ...] = ()
    world_inputs: bool = False  # the world's constants are inputs: one model serves any world

    def serves(self) -> str:
        """Which worlds the model serves, as README, docs and REPORT.md say it."""
        if self.world_inputs:
            return "any world (its constants are inputs)"
        built = ", ".join(f"{world} (model.{key})" for key, world in self.fixed_world)
        return f"only its own {built}" if built else "any world (none built in)"


# Every network of pantry.model (its registry, pantry.model.MODELS, has these names) and the
# rule-based references beside them, by ModelConfig.name (relational_plus is a relational).
MODEL_FACTS: dict[str, ModelFacts] = {
    "gnn": ModelFacts(LEARNS_FROM_GEOMETRY),
    "mlp": ModelFacts(LEARNS_FROM_GEOMETRY),
    "baseline": ModelFacts(NO_INPUT),
    "relational": ModelFacts(LEARNS_FROM_GEOMETRY),
    "attention": ModelFacts(LEARNS_FROM_GEOMETRY),
    "geometric": ModelFacts(GIVEN_PREDICATES, fixed_world=(("clearance", "gripper_clearance"),)),
    "learned": ModelFacts(LEARNS_FROM_GEOMETRY, world_inputs=True),
}
# Not networks (no `pantry train`): a depth-limited decision tree over geometric's features
# (pantry.evaluate.reference), fitted for the training world's clearance.
REFERENCE_FACTS: dict[str, ModelFacts] = {
    "tree": ModelFacts(GIVEN_PREDICATES, fixed_world=(("clearance", "gripper_clearance"),)),
}


def model_facts(name: str) -> ModelFacts:
    """The facts of model or reference `name` (a ModelConfig.name, or its report label's first word)."""
    name = name.split(" ", 1)[0]
    facts = MODEL_FACTS.get(name) or REFERENCE_FACTS.get(name)
    if facts is None:
        raise PantryError(f"model {name!r} has no entry in pantry.config.MODEL_FACTS")
    return facts


def check_world(name: str, constants: dict[str, Any], world: Any, model: str, other: str) -> None:
    """Refuse, with one line, a model with a world constant built in (`constants`: its config,
    e.g. {"clearance": 0.03}) on a world (a WorldConfig or a dataset's recorded world dict)
    whose value differs; a model that takes the world's constants as inputs, or has none
    built in, accepts any world. `model` and `other` name the two sides in the message.
    The one rule of `pantry train`, `pantry evaluate` and `pantry rollout`."""
    facts = model_facts(name)
    if facts.world_inputs:
        return
    recorded = dataclasses.asdict(world) if dataclasses.is_dataclass(world) else world
    if not isinstance(recorded, dict):
        return  # a dataset without a recorded world: nothing to compare
    for model_key, world_key in facts.fixed_world:
        built, found = constants.get(model_key), recorded.get(world_key)
        if isinstance(built, (int, float)) and isinstance(found, (int, float)) and abs(built - found) > 1e-9:
            raise PantryError(
                f"{model} is built for {world_key}={built} (model.{model_key}), but {other} has "
                f"world.{world_key}={found}: it serves only its own world; train one with "
                f"model.{model_key}={found} on data of that world"
            )


BUILTIN_MODELS = tuple(MODEL_FACTS)  # the names `model._target_` networks cannot take


def name_custom_model(cfg: DictConfig) -> None:
    """Name a `model._target_` network after its class (lower case) unless `model.name` was
    set to something that is not a built-in name, so that `out: runs/${model.name}_s${seed}`
    and the report's rows say which network ran. Called before interpolations resolve."""
    model = cfg.get("model") if isinstance(cfg, DictConfig) else None
    if not isinstance(model, DictConfig) or not model.get("_target_"):
        return
    if model.get("name") in BUILTIN_MODELS:
        with open_dict(model):
            model.name = str(model._target_).rpartition(".")[2].lower()


@dataclass
class ModelConfig:
    """A network of `pantry.model` (DESIGN.md section 5); defaults are the paper's."""

    name: str = "gnn"  # gnn | mlp | baseline | relational | attention (see conf/model/)
    hidden: int = 50  # the paper's layer width
    layers: int = 2  # hidden layers (GraphConv for gnn, Linear for mlp, rounds, encoder layers)
    # GraphConv neighbour aggregation: add (the paper) or mean; the relational network also
    # takes max and several joined by '+' (max+mean: concatenated)
    aggr: str = "add"
    n_objects: int = 5  # mlp only: the fixed scene size its input is built for
    include_sizes: bool = False  # append the box sizes to the paper's (pos, goal) features
    residual: bool = False  # relational: residual node updates from the second round on
    norm: bool = False  # relational: LayerNorm on the node states after every round
    heads: int = 4  # attention: heads per layer (must divide hidden)
    clearance: float = 0.03  # geometric: the world's gripper_clearance, which its hemmed-in relation uses
    reach: float = 2.0  # learned: pairs whose footprints come closer than this many clearances pass messages
    # learned: where its inputs saturate, in clearances (distances to the table's edges; the
    # pairs' corner offsets); these defaults are the first design's, conf/model/learned.yaml's
    # the ones that extrapolate (pantry/model/learned.py)
    edge_clip: float = 10.0
    pair_low: float = -20.0
    pair_high: float = 20.0
    # Your own network (pantry/model/custom.py): `model._target_=my_package.MyNet`, built by
    # Hydra's instantiate with `args` (`+model.args.heads=4`); its name is the class name.
    _target_: str = ""
    args: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _finite(self, "model.")
        if self._target_:
            _require(
                self.name not in BUILTIN_MODELS,
                f"model.name={self.name!r} is a built-in network's; name model._target_={self._target_} otherwise",
            )
            _require(self.name.isidentifier(), f"model.name must be a plain word, got {self.name!r}")
            return
        _require(not self.args, "model.args needs model._target_ (the class they are passed to)")
        choices = BUILTIN_MODELS
        _require(self.name in choices, f"model.name must be one of {choices}, got {self.name!r}")
        _require(self.hidden >= 1, f"model.hidden must be >= 1, got {self.hidden!r}")
        _require(self.layers >= 1, f"model.layers must be >= 1, got {self.layers!r}")
        _require(self.hidden <= MAX_HIDDEN, f"model.hidden must be <= {MAX_HIDDEN}, got {self.hidden!r}")
        _require(self.layers <= MAX_LAYERS, f"model.layers must be <= {MAX_LAYERS}, got {self.layers!r}")
        aggrs = ("add", "mean", "max")
        parts = self.aggr.split("+")
        _require(
            all(p in aggrs for p in parts) and len(set(parts)) == len(parts),
            f"model.aggr must be one of {aggrs} or several joined by '+', got {self.aggr!r}",
        )
        _require(
            self.name in ("relational", "geometric", "learned") or self.aggr in ("add", "mean"),
            f"model.aggr={self.aggr} needs model=relational; GraphConv ({self.name}) sums or averages",
        )
        _require(
            self.name != "geometric" or self.include_sizes,
            "model=geometric needs model.include_sizes=true: its relations are between boxes",
        )
        _require(
            self.name != "learned" or self.aggr == "max",
            f"model=learned pools its messages by max only (a sum does not extrapolate), got aggr={self.aggr}",
        )
        _require(
            self.name != "learned" or self.include_sizes,
            "model=learned needs model.include_sizes=true: it compares boxes",
        )
        _require(self.clearance > 0, f"model.clearance must be > 0, got {self.clearance!r}")
        _require(self.reach > 0, f"model.reach must be > 0, got {self.reach!r}")
        _require(self.edge_clip > 0, f"model.edge_clip must be > 0, got {self.edge_clip!r}")
        _require(
            self.pair_low < 0 < self.pair_high,
            f"model.pair_low must be < 0 < model.pair_high, got {self.pair_low!r}, {self.pair_high!r}",
        )
        _require(
            self.name != "attention" or (self.heads >= 1 and self.hidden % self.heads == 0),
            f"model.heads must be >= 1 and divide model.hidden={self.hidden}, got {self.heads!r}",
        )
        _require(self.n_objects >= 1, f"model.n_objects must be >= 1, got {self.n_objects!r}")

    @property
    def include_world(self) -> bool:
        """Whether the network takes its world's constants (keys.WORLD_FEATURES) as inputs
        (MODEL_FACTS' world_inputs: the same record the world check reads)."""
        return not self._target_ and MODEL_FACTS[self.name].world_inputs

    @property
    def in_features(self) -> int:
        return (9 if self.include_sizes else 6) + (len(WORLD_FEATURES) if self.include_world else 0)

    def check_world(self, world: Any, model: str, other: str) -> None:
        """:func:`check_world` for this model: refuse a world it was not built for."""
        if self._target_:  # the user's network is handed poses, goals and sizes, no world constant
            return
        check_world(self.name, dataclasses.asdict(self), world, model, other)


@dataclass
class ZeroShotConfig:
    """Fresh datasets to score a model on, one per object count (pantry evaluate)."""

    n_objects: list[int] = field(default_factory=list)  # empty: no evaluation after training
    n_graphs: int = 1000  # the paper: 1000 fresh states per object count
    seed: int = 1000  # must differ from every training dataset's seed
    data_root: str = "datasets/eval"  # generated evaluation datasets are cached here

    def __post_init__(self) -> None:
        _finite(self, "evaluate.")
        for n in self.n_objects:
            _require(1 <= n <= MAX_OBJECTS, f"evaluate.n_objects must all be in 1..{MAX_OBJECTS}, got {n!r}")
            _node_rows(self.n_graphs, n, "evaluate.n_graphs")
        _require(self.n_graphs >= 1, f"evaluate.n_graphs must be >= 1, got {self.n_graphs!r}")
        _node_rows(self.n_graphs, max(self.n_objects, default=1), "evaluate.n_graphs")
        _require(self.seed >= 0, f"evaluate.seed must be >= 0, got {self.seed!r}")
        _require(bool(self.data_root), "evaluate.data_root must name a folder, got an empty path")
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed!r}")


@dataclass
class TrainConfig:
    """`pantry train`: fit a model on one or more datasets."""

    data: Any = "datasets/n5_s0"  # a dataset folder, or a list of them (concatenated)
    seed: int = 0  # initialisation, split and batch order
    epochs: int = 100
    batch_size: int = 32  # graphs per optimiser step (the paper does not say)
    lr: float = 3e-3  # the paper's learning rate, Adam
    # episode: no episode's states on both sides (honest); graph: the paper's shuffle of states,
    # which puts neighbouring states of one episode in train and test alike (it leaks)
    split: str = "episode"
    train_fraction: float = 0.7
    test_fraction: float = 0.2  # the rest (10 %) is validation
    out: str = "runs/gnn_s0"
    resume: bool = False  # continue an interrupted run from OUT/checkpoint.pt
    overwrite: bool = False  # replace a finished run made with another config
    rerun: str = "off"  # off | save (OUT/train.rrd) | spawn | connect
    rerun_url: str = "rerun+http://127.0.0.1:9876/proxy"  # for rerun=connect
    progress: str = "auto"  # auto: a bar on a terminal, plain lines in a log; true | false
    threads: int = 1  # torch intra-op threads; small graphs run fastest on one
    score_every: int = 10  # train and val scored every k epochs (and first, last); test every epoch
    checkpoint_every: int = 10  # checkpoint and metrics.parquet every k epochs, and at the end
    fused: bool = False  # Adam's fused kernel: faster steps, last-bit differences in the weights
    # Read the datasets in Parquet record batches into the training tensors, never a whole
    # table (pantry/dataset/stream.py): the same bytes out, less memory held while reading.
    # auto: when their files exceed STREAM_ABOVE_BYTES on disk | true | false
    stream: str = "auto"
    # Training for generalisation (pantry/train/schedule.py)
    lr_schedule: str = "constant"  # constant (the paper) | cosine | onecycle
    class_weighted: bool = False  # inverse-frequency class weights in the loss
    # > 0: an intermediate label's loss aims at p(intermediate) = 1 - this, the rest on leave, so
    # that confident targets outrank parkings (the expert's order; pantry.train.loop.seed_losses)
    intermediate_smoothing: float = 0.0
    patience: int = 0  # > 0: stop after this many epochs without a better val accuracy
    select: str = "last"  # last: the last epoch's weights | best_val: the best val accuracy's
    model: ModelConfig = field(default_factory=ModelConfig)
    evaluate: ZeroShotConfig = field(default_factory=ZeroShotConfig)  # zero-shot after training

    def __post_init__(self) -> None:
        self.progress = progress_mode(self.progress)
        stream = str(self.stream).strip().lower()  # Hydra hands `stream=true` over as a bool
        _require(
            stream in ("auto", "true", "false"), f"stream must be auto, true or false, got {self.stream!r}"
        )
        self.stream = stream
        _finite(self, "")
        if isinstance(self.data, str):
            self.data = [self.data]
        self.data = [str(d) for d in self.data]
        _require(len(self.data) > 0 and all(self.data), f"data must name dataset folders, got {self.data!r}")
        same = [
            d for i, d in enumerate(self.data) if os.path.normpath(d) in map(os.path.normpath, self.data[:i])
        ]
        _require(
            not same,
            f"data names {(same or [''])[0]!r} twice: its states would be trained on twice and could "
            "land on both sides of the split",
        )
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed!r}")
        _require(1 <= self.epochs <= MAX_EPOCHS, f"epochs must be in 1..{MAX_EPOCHS}, got {self.epochs!r}")
        _require(bool(self.out), "out must name a folder, got an empty path")
        _require(self.batch_size >= 1, f"batch_size must be >= 1, got {self.batch_size!r}")
        _require(0 < self.lr <= MAX_LR, f"lr must be in (0, {MAX_LR:g}], got {self.lr!r}")
        _require(
            self.split in ("graph", "episode"), f"split must be 'graph' or 'episode', got {self.split!r}"
        )
        _require(
            self.train_fraction > 0
            and self.test_fraction >= 0
            and self.train_fraction + self.test_fraction <= 1,
            f"train_fraction + test_fraction must be in (0, 1], got {self.train_fraction!r} + {self.test_fraction!r}",
        )
        modes = ("off", "save", "spawn", "connect")
        _require(self.rerun in modes, f"rerun must be one of {modes}, got {self.rerun!r}")
        _require(
            1 <= self.threads <= MAX_THREADS, f"threads must be in 1..{MAX_THREADS}, got {self.threads!r}"
        )
        schedules = ("constant", "cosine", "onecycle")
        _require(
            self.lr_schedule in schedules, f"lr_schedule must be one of {schedules}, got {self.lr_schedule!r}"
        )
        _require(self.patience >= 0, f"patience must be >= 0 (0: off), got {self.patience!r}")
        _require(
            0 <= self.intermediate_smoothing < 0.5,
            f"intermediate_smoothing must be in [0, 0.5) (argmax stays intermediate), got {self.intermediate_smoothing!r}",
        )
        _require(self.select in ("last", "best_val"), f"select must be last or best_val, got {self.select!r}")
        _require(self.score_every >= 1, f"score_every must be >= 1, got {self.score_every!r}")
        _require(self.checkpoint_every >= 1, f"checkpoint_every must be >= 1, got {self.checkpoint_every!r}")


@dataclass
class EvaluateConfig:
    """`pantry evaluate`: zero-shot accuracy of a trained run on fresh datasets per object count."""

    run: str = "runs/gnn_s0"  # a `pantry train` output folder
    n_objects: list[int] = field(default_factory=lambda: list(range(1, 16)))  # the paper's figure 5
    n_graphs: int = 1000  # the paper: 1000 fresh states per object count
    seed: int = 1000  # evaluation scenes; must differ from every training dataset's seed
    data: list[str] = field(default_factory=list)  # explicit datasets instead of generating them
    data_root: str = "datasets/eval"  # where generated evaluation datasets are cached
    split: str = ""  # train|test|val: score on those states of split_run's split.parquet instead
    split_run: str = "${run}"  # whose split: another run's, to score a model on its test set
    out: str = "${run}/eval"
    overwrite: bool = False  # replace an evaluation made with another config
    progress: str = "auto"  # auto: a bar on a terminal, plain lines in a log; true | false
    threads: int = 1

    def __post_init__(self) -> None:
        self.progress = progress_mode(self.progress)
        _finite(self, "")
        _require(
            len(self.n_objects) > 0 or len(self.data) > 0, "n_objects must list at least one object count"
        )
        _require(bool(self.out), "out must name a folder, got an empty path")
        _require(bool(self.data_root), "data_root must name a folder, got an empty path")
        for n in self.n_objects:
            _require(1 <= n <= MAX_OBJECTS, f"n_objects must all be in 1..{MAX_OBJECTS}, got {n!r}")
            _node_rows(self.n_graphs, n, "n_graphs")
        _require(self.n_graphs >= 1, f"n_graphs must be >= 1, got {self.n_graphs!r}")
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed!r}")
        _require(
            1 <= self.threads <= MAX_THREADS, f"threads must be in 1..{MAX_THREADS}, got {self.threads!r}"
        )
        splits = ("", "train", "test", "val")
        _require(self.split in splits, f"split must be one of {splits}, got {self.split!r}")


@dataclass
class ReportConfig:
    """`pantry report`: tables, figures and REPORT.md for every run under a sweep folder."""

    sweep: str = "runs/paper"  # searched recursively for run folders (their manifests say train)
    out: str = "${sweep}/report"  # beside the runs, so a sweep folder carries its own report
    overwrite: bool = False  # replace a report of another sweep

    def __post_init__(self) -> None:
        _require(bool(self.sweep), "sweep must name a folder, got an empty string")
        _require(bool(self.out), "out must name a folder, got an empty string")


@dataclass
class CameraConfig:
    """A pinhole camera over the table (conf/sim/): image size, field of view, pose."""

    width: int = 320  # pixels: 4 mm per pixel on the table; ER_TINY_RENDERER takes ~40 ms here
    height: int = 240
    fov_y: float = 35.0  # vertical field of view, degrees: the table and strip just fill the image
    near: float = 0.1  # clipping planes, metres: the depth buffer's range
    far: float = 3.0
    eye: list[float] = field(default_factory=lambda: [0.4, -0.55, 1.25])  # in front, above, looking down
    target: list[float] = field(default_factory=lambda: [0.4, 0.45, 0.0])  # the table's centre
    # Where the first view misses an object, the camera moves to the mirrored pose behind the table
    # and looks again (perception=camera); false: one view only.
    second_view: bool = True
    # Depth noise: Gaussian, its std grows with distance (std = noise * depth); dropout: pixels lost.
    depth_noise: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        _require(
            self.width >= 8 and self.height >= 8,
            f"sim.camera image must be >= 8 x 8, got {self.width} x {self.height}",
        )
        _require(0 < self.fov_y < 170, f"sim.camera.fov_y must be in (0, 170) degrees, got {self.fov_y!r}")
        _require(
            0 < self.near < self.far, f"sim.camera needs 0 < near < far, got {self.near!r}, {self.far!r}"
        )
        _require(len(self.eye) == 3 and len(self.target) == 3, "sim.camera.eye and target must be (x, y, z)")
        _require(self.depth_noise >= 0, f"sim.camera.depth_noise must be >= 0, got {self.depth_noise!r}")
        _require(0 <= self.dropout < 1, f"sim.camera.dropout must be in [0, 1), got {self.dropout!r}")


@dataclass
class SimConfig:
    """The physics world of perception=camera / executor=arm (conf/sim/default.yaml)."""

    gravity: float = 9.81  # m/s^2
    time_step: float = 1 / 480  # half PyBullet's default: tall stacks on narrow boxes sway < 1 mm
    solver_iterations: int = 20  # fewer lets tall stacks sway; more costs time
    friction: float = 0.6  # cardboard on cardboard and wood
    spinning_friction: float = 0.001
    restitution: float = 0.0  # boxes do not bounce
    density: float = 400.0  # kg/m^3: a cracker box (2 litres) weighs 0.8 kg
    settle_steps: int = 240  # half a second of physics after every placement
    # The Panda hangs from an overhead rail along x (a prismatic joint) above y = rail_y:
    # no base pose beside the table reaches the whole 0.8 x 0.9 m top gripper-down.
    rail_y: float = 0.45  # over the middle of work area + strip
    mount_height: float = 1.1  # base above the table top: reaches z = 0.02 .. 0.9 everywhere
    finger_stroke: float = (
        0.065  # per finger; the URDF's 0.04 cannot straddle the 85 mm tuna can, and a wider
    )
    # stroke lets more boxes be taken across either side, away from a tall neighbour. 65 mm, not 60:
    # the pudding box (110 mm) across its long side needs 55 + FINGER_CLEARANCE = 61 mm; with one
    # closing axis only, a goal with a neighbour within a finger's thickness on it was refused
    # (2 of 3 episodes at n = 15, world=sim, seed 2000; both solved at 65 mm).
    # A hardware choice (docs/sim.md): each finger on a slim rod this long, so the palm and the
    # wrist ride this much higher above what the fingertips hold; the rail is raised by as much.
    finger_extension: float = 0.3
    grasp_depth: float = 0.02  # how far below an object's top the fingertips close
    clearance: float = 0.04  # transport height above everything under the path
    approach: float = 0.08  # pre-grasp / pre-place height above the grasp pose
    # The arm's motion, driven through physics: along each leg of the path the hand speeds up
    # and slows down at `acceleration`, to at most `speed` (at most `carry_speed` holding a box,
    # whose friction grip slips under a jerk), and no joint turns faster than `joint_speed`.
    speed: float = 1.0  # m/s
    carry_speed: float = 0.5  # m/s
    acceleration: float = 5.0  # m/s^2
    carry_acceleration: float = 2.0  # m/s^2: a 0.8 kg box then pulls 1.6 N on a grip of about 50 N
    joint_speed: float = 2.0  # rad/s (the Franka's joints: 2.2 to 2.6)
    waypoint_spacing: float = 0.01  # metres between interpolated hand targets
    place_tol: float = 0.01  # a placed object settled further than this from its target: slipped
    disturb_tol: float = 0.005  # another object moved more than this: disturbed
    tilt_tol: float = 0.1  # radians; a box tilted more than this is no longer upright: unstable
    # The episode's verdict (pantry.sim.goal): after the last move the simulator settles and every
    # body must lie within goal_tol metres of its goal pose, goal_tilt_tol radians of upright and
    # goal_yaw_tol radians of the goal's yaw (ravens' placing tasks: 1 cm and 15 degrees).
    goal_tol: float = 0.01
    goal_tilt_tol: float = 0.1
    goal_yaw_tol: float = 0.1
    # The planner's "at its goal" (pantry.sim.belief): a measured pose this close (metres) to the
    # goal is planned as at it; half the verdict's goal_tol, so a reading must be 5 mm wrong to
    # turn an object off its goal into a believed success (the verdict counts those).
    accept_tol: float = 0.005
    # A deviation from the world's rule, for simulated rollouts only: sampled stacks keep their
    # top box's centre this far inside the carrier (physics tips a box balanced on an edge).
    stack_inset: float = 0.005
    # Another, for the arm: a sampled stack's top box stands with its whole footprint on its carrier,
    # so no box overhangs another's start or goal, where a gripper from above cannot go.
    stack_within: bool = True
    # Recovery: a move that failed in the world (a missed grasp, a drop, a slip, a neighbour
    # knocked, an object not seen) is followed by a fresh look and a new plan from the policy,
    # at most `retries` times an episode; the next failure ends it (move_failed).
    retries: int = 3
    # An episode ends as `time_budget` once its simulated time (physics steps x time_step)
    # passes this many seconds per object (a move takes 5 to 15 s).
    time_budget: float = 60.0
    camera: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self) -> None:
        for name in (
            "gravity",
            "time_step",
            "density",
            "mount_height",
            "speed",
            "carry_speed",
            "acceleration",
            "carry_acceleration",
            "joint_speed",
            "waypoint_spacing",
        ):
            value = getattr(self, name)
            _require(value > 0, f"sim.{name} must be > 0, got {value!r}")
        for name in (
            "friction",
            "spinning_friction",
            "restitution",
            "grasp_depth",
            "clearance",
            "approach",
            "stack_inset",
            "finger_extension",
        ):
            value = getattr(self, name)
            _require(value >= 0, f"sim.{name} must be >= 0, got {value!r}")
        for name in ("solver_iterations",):
            value = getattr(self, name)
            _require(value >= 1, f"sim.{name} must be >= 1, got {value!r}")
        _require(
            self.settle_steps >= 1,
            f"sim.settle_steps must be >= 1 (physics steps after every placement and before the verdict), "
            f"got {self.settle_steps!r}",
        )
        _require(self.retries >= 0, f"sim.retries must be >= 0, got {self.retries!r}")
        _require(
            self.time_budget > 0,
            f"sim.time_budget must be > 0 (seconds per object), got {self.time_budget!r}",
        )
        _require(
            0 < self.finger_stroke <= 0.1,
            f"sim.finger_stroke must be in (0, 0.1] m, got {self.finger_stroke!r}",
        )
        for name in (
            "place_tol",
            "disturb_tol",
            "tilt_tol",
            "goal_tol",
            "goal_tilt_tol",
            "goal_yaw_tol",
            "accept_tol",
        ):
            value = getattr(self, name)
            _require(value > 0, f"sim.{name} must be > 0, got {value!r}")


SIM_CONDITIONS = ("truth", "camera", "camera_noisy")  # profile=sim: perception, and the camera's depth noise
PERCEPTIONS = ("truth", "camera")  # what the policy sees: the simulator's poses, or a depth camera's estimate
REPRODUCE_EXECUTORS = ("local", "ray")  # where `pantry reproduce` runs its jobs
EXECUTORS = ("teleport", "arm")  # how a move happens: the world's transition, or a simulated pick-and-place


POLICIES = ("expert", "model", "masked", "ordered", "random", "verified", "lookahead")
MODEL_POLICIES = (
    "model",
    "masked",
    "ordered",
    "verified",
    "lookahead",
)  # the policies that need a trained run


@dataclass
class PolicyConfig:
    """Who picks the moves (conf/policy/): the expert, a trained run, or chance."""

    name: str = "expert"  # expert | model | masked | ordered | random | verified | lookahead

    def __post_init__(self) -> None:
        _require(self.name in POLICIES, f"policy.name must be one of {POLICIES}, got {self.name!r}")


@dataclass
class RolloutConfig:
    """`pantry rollout`: run a policy closed-loop on fresh scenes and log every episode."""

    run: str = ""  # a `pantry train` output folder; empty is fine for the expert and random policies
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    n_objects: int = 15  # the paper's hardest scenes; the models train on 5
    episodes: int = 100
    seed: int = 2000  # scene k is drawn from default_rng([seed, k]); keep it apart from dataset seeds
    step_budget_factor: int = 3  # an episode ends unsolved after this many moves per object (expert: <= 2)
    out: str = "runs/rollout_expert_n15"
    overwrite: bool = False  # replace a rollout made with another config
    log: bool = True  # write rollouts.mcap (off only to measure what logging costs)
    # Log time of the first step: "now" (the wall clock at the rollout's start; the
    # resolved value is recorded in the log's config, so rerunning that config gives the
    # same bytes), nanoseconds since 1970, or an ISO 8601 time (UTC unless it says).
    log_start: str = "now"
    log_step_seconds: float = 1.0  # log time between steps: Foxglove plays this fast at 1x
    # A text label over each object in the log's Foxglove scene (class, the expert's class,
    # probabilities): off by default, since it is most of a logged step's bytes and writing time.
    scene_text: bool = False
    progress: str = "auto"  # auto: a bar on a terminal, plain lines in a log; true | false
    threads: int = 1  # torch intra-op threads; one scene at a time runs fastest on one
    # Scenes must match what the model was trained on: with a run, the table, catalog
    # and expert come from its training dataset's info.json; false uses world/expert below.
    world_from_run: bool = True
    max_skip_fraction: float = 0.5  # more scenes without an intermediate pose: the table is too crowded
    world: WorldConfig = field(default_factory=WorldConfig)  # replaced by the run's when world_from_run
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    # The paper's whole pipeline in simulation (pantry.sim); the defaults are the plain loop.
    perception: str = "truth"  # truth | camera (poses estimated from a rendered depth image)
    executor: str = "teleport"  # teleport | arm (a simulated Panda picks and places)
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        self.progress = progress_mode(self.progress)
        _require(self.log_step_seconds > 0, f"log_step_seconds must be > 0, got {self.log_step_seconds!r}")
        self.log_start = str(self.log_start)
        _finite(self, "")
        _require(
            self.perception in PERCEPTIONS,
            f"perception must be one of {PERCEPTIONS}, got {self.perception!r}",
        )
        _require(self.executor in EXECUTORS, f"executor must be one of {EXECUTORS}, got {self.executor!r}")
        name = self.policy.name
        _require(
            bool(self.run) or name not in MODEL_POLICIES,
            f"policy={name} needs run=DIR, a `pantry train` output folder",
        )
        _require(self.n_objects >= 1, f"n_objects must be >= 1, got {self.n_objects!r}")
        _require(self.n_objects <= 1000, f"n_objects must be <= 1000, got {self.n_objects!r}")
        _require(
            1 <= self.episodes <= MAX_EPISODES,
            f"episodes must be in 1..{MAX_EPISODES}, got {self.episodes!r}",
        )
        check_grid(self.world, self.expert)
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed!r}")
        _require(
            self.step_budget_factor >= 1,
            f"step_budget_factor must be >= 1 (moves per object), got {self.step_budget_factor!r}",
        )
        _require(bool(self.out), "out must name a folder, got an empty string")
        _require(
            1 <= self.threads <= MAX_THREADS, f"threads must be in 1..{MAX_THREADS}, got {self.threads!r}"
        )
        _require(
            0 <= self.max_skip_fraction < 1,
            f"max_skip_fraction must be in [0, 1), got {self.max_skip_fraction!r}",
        )
        _require(
            len(self.world.objects) > 0, "world.objects is empty: pick a catalog, e.g. world/objects=ycb"
        )
        if self.executor == "arm":
            check_gripper(self.sim, self.world.objects)

    @property
    def simulated(self) -> bool:
        """Whether the loop runs in the physics simulator (anything but the defaults)."""
        return self.perception != "truth" or self.executor != "teleport"

    @property
    def step_budget(self) -> int:
        """Moves an episode may take before it ends unsolved."""
        return self.step_budget_factor * self.n_objects


@dataclass
class ReproduceConfig:
    """`pantry reproduce`: the paper's protocol end to end (conf/profile/: paper, smoke)."""

    out: str = "runs/paper"
    data_root: str = "datasets"  # training and evaluation datasets go here (DVC outputs)
    # the paper trains on 5-object scenes, 1000 of them; a list of counts mixes one dataset of
    # train_graphs states per count (profile=beyond: every count 1..10)
    train_objects: Any = 5
    train_graphs: int = 1000
    train_seed: int = 0
    eval_objects: list[int] = field(default_factory=lambda: list(range(1, 16)))
    eval_graphs: int = 1000
    eval_seed: int = 1000
    models: list[str] = field(default_factory=lambda: ["gnn", "mlp", "baseline"])
    # The paper's curves: min, mean and max over 10 seeds. A list (what dvc.yaml's matrix
    # needs, from the same profile file); a count n means seeds 0..n-1.
    seeds: Any = field(default_factory=lambda: list(range(10)))
    epochs: int = 100
    batch_size: int = 32
    lr: float = 3e-3
    split: str = "episode"  # profile=paper sets graph, the paper's (leaky) split, beside fresh states
    # further `pantry train` options for every run (e.g. lr_schedule: cosine, select: best_val)
    train_options: dict[str, Any] = field(default_factory=dict)
    jobs: int = 2  # worker processes for training and generation (the machine has 2 cores)
    # Where the protocol's jobs run: `local`, `jobs` processes of this machine; `ray`, tasks
    # of a Ray cluster (pantry.reproduce.on_ray), each retried up to `ray_retries` times
    # when its node is lost. `ray_address`: "" starts a Ray cluster of `jobs` CPUs on this
    # machine for the command, `auto` (or HOST:PORT) joins a running one, whose nodes share
    # this file system.
    executor: str = "local"
    ray_address: str = ""
    ray_retries: int = 3
    progress: str = "auto"  # auto: a bar on a terminal, plain lines in a log; true | false
    # Replace datasets under data_root and runs under OUT that were made with another config
    # (each stage's own overwrite=true); without it those are refused, as every stage does.
    overwrite: bool = False
    # Closed-loop rollouts of the first seed's run of `rollout_model` (the paper's section 3.2 loop).
    rollout_model: str = "gnn"
    rollout_policies: list[str] = field(default_factory=lambda: ["expert", "model", "masked", "random"])
    rollout_objects: list[int] = field(default_factory=lambda: [5, 15])
    rollout_episodes: Any = 100  # per rollout count, or a list: one number per rollout_objects entry
    rollout_seed: int = 2000
    # The learning curve (profile=beyond): `curve_models` trained on train_graphs_k states per
    # count for each k of `curve_graphs` (seed 0, the main runs' options), scored on fresh states
    # of `curve_objects`; the main runs (train_graphs per count) are its largest point. Each
    # smaller set trains for more epochs, epochs * train_graphs / k, at most `curve_epoch_factor` x.
    curve_models: list[str] = field(default_factory=list)
    curve_graphs: list[int] = field(default_factory=list)
    curve_objects: list[int] = field(default_factory=list)
    curve_epoch_factor: int = 4
    # Plans against the shortest (profile=beyond): the expert, the optimal planner (n <= 6) and
    # the rollout model's masked and verified policies on the same scenes; and the expert's
    # staging against nearest_free intermediate poses by steps and travel. Empty lists: skipped.
    optimal_objects: list[int] = field(default_factory=list)
    strategy_objects: list[int] = field(default_factory=list)
    optimal_scenes: int = 20
    optimal_seed: int = 3000
    # The simulated loop (profile=sim, pantry.sim): each of `sim_policies` on the arm, with
    # truth and camera perception, the camera noise-free and noisy, at each of `sim_objects`
    # ([]: skipped), on `sim_world` (profile=sim: conf/world/sim.yaml).
    sim_objects: list[int] = field(default_factory=list)
    sim_policies: list[str] = field(default_factory=lambda: ["expert", "masked"])
    sim_episodes: Any = 10  # per rollout, or a list: one number per sim_objects entry
    sim_depth_noise: float = 0.005  # the noisy camera: depth noise std, as a fraction of the depth
    sim_dropout: float = 0.05  # and the fraction of pixels without a reading
    # Which of those rollouts run, by the folder names under OUT/sim/, `<policy>_<condition>_n<n>`
    # (conditions SIM_CONDITIONS), e.g. expert_camera_noisy_n15; []: every combination.
    sim_rows: list[str] = field(default_factory=list)
    # The rule-based reference (profile=beyond, pantry.evaluate.reference): a decision tree of
    # at most `reference_depth` levels over geometric's features, fitted on the first seed's
    # training split, scored on the evaluation data and the world variants. 0: skipped.
    reference_depth: int = 0
    # Worlds no model was trained on (profile=beyond, pantry.reproduce.worlds): name -> keys of
    # `world` to change (any WorldConfig field; `catalog`: a conf/world/objects option;
    # `size_scale`: every object's sizes times this). Each first seed's run is scored without
    # retraining on `world_graphs` fresh states of `world_objects` objects and rolled out with
    # `world_policy` for `world_episodes` episodes, beside the training world itself.
    world_variants: dict[str, dict[str, Any]] = field(default_factory=dict)
    world_objects: int = 10
    world_graphs: int = 200
    world_episodes: int = 20
    world_policy: str = "masked"
    world_seed: int = 4000
    # Main runs of a model trained otherwise than the rest (profile=beyond: model=learned at
    # issue 21's size): model option -> any of `train_graphs` (states per count, on datasets of
    # its own), `epochs`, `seeds` (a count: the first that many of `seeds`), `train_options`
    # (over the profile's), `curve_graphs` (its learning curve's sizes, if curve_models has
    # it), `worlds_per_count` (> 0: each count's states split over that many worlds drawn
    # around `world`, pantry.dataset.varied; `base_share` of them `world` itself). Its
    # evaluations, worlds and learning curve follow its runs.
    model_runs: dict[str, dict[str, Any]] = field(default_factory=dict)
    # Closed-loop rollouts of other models' first seed besides rollout_model's, each entry
    # {model: option, policies: [...], objects: [...], episodes: [one per objects entry]}; the
    # expert solves each count's scenes once for every model and policy (scene k is the same).
    model_rollouts: list[dict[str, Any]] = field(default_factory=list)
    world: WorldConfig = field(default_factory=WorldConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    sim_world: WorldConfig = field(default_factory=WorldConfig)

    def __post_init__(self) -> None:
        self.progress = progress_mode(self.progress)
        _require(
            0 <= self.reference_depth <= 64, f"reference_depth must be in 0..64, got {self.reference_depth!r}"
        )
        _require(
            self.executor in REPRODUCE_EXECUTORS,
            f"executor must be one of {REPRODUCE_EXECUTORS}, got {self.executor!r}",
        )
        _require(self.ray_retries >= 0, f"ray_retries must be >= 0, got {self.ray_retries!r}")
        for name, overrides in self.world_variants.items():
            _require(
                bool(name) and name.replace("_", "").replace(".", "").replace("-", "").isalnum(),
                f"world_variants: {name!r} must be a folder name of letters, digits, '_', '.', '-'",
            )
            variant_world(self.world, dict(overrides), f"world_variants.{name}")
        _require(
            1 <= self.world_objects <= MAX_OBJECTS,
            f"world_objects must be in 1..{MAX_OBJECTS}, got {self.world_objects!r}",
        )
        _require(self.world_graphs >= 1, f"world_graphs must be >= 1, got {self.world_graphs!r}")
        _require(
            1 <= self.world_episodes <= MAX_EPISODES,
            f"world_episodes must be in 1..{MAX_EPISODES}, got {self.world_episodes!r}",
        )
        PolicyConfig(name=self.world_policy)  # names the bad policy
        _require(self.world_seed >= 0, f"world_seed must be >= 0, got {self.world_seed!r}")
        _finite(self, "")
        for name in [*self.rollout_policies, *self.sim_policies]:
            PolicyConfig(name=name)  # names the bad policy
        _require(
            not any(p in MODEL_POLICIES for p in self.sim_policies) or self.rollout_model in self.models,
            f"rollout_model={self.rollout_model!r} must be one of the trained models {self.models}",
        )
        episodes = self.sim_episodes
        if isinstance(episodes, int) and not isinstance(episodes, bool):
            episodes = [episodes] * len(self.sim_objects)
        _require(
            isinstance(episodes, list)
            and len(episodes) == len(self.sim_objects)
            and all(
                isinstance(e, int) and not isinstance(e, bool) and 1 <= e <= MAX_EPISODES for e in episodes
            )
            and (not isinstance(self.sim_episodes, int) or 1 <= self.sim_episodes <= MAX_EPISODES),
            f"sim_episodes must be a count in 1..{MAX_EPISODES} or one per sim_objects "
            f"({len(self.sim_objects)}), got {self.sim_episodes!r}",
        )
        self.sim_episodes = list(episodes) if isinstance(self.sim_episodes, list) else self.sim_episodes
        _require(
            all(isinstance(n, int) and 1 <= n <= MAX_OBJECTS for n in self.sim_objects),
            f"sim_objects must be counts in 1..{MAX_OBJECTS}, got {self.sim_objects!r}",
        )
        combinations = [
            f"{p}_{c}_n{n}" for n in self.sim_objects for p in self.sim_policies for c in SIM_CONDITIONS
        ]
        unknown = [row for row in self.sim_rows if row not in combinations] or [None]
        _require(
            unknown == [None],
            f"sim_rows: {unknown[0]!r} is not one of sim_policies x {SIM_CONDITIONS} x sim_objects "
            f"(<policy>_<condition>_n<n>: {combinations[:2]}, ...)",
        )
        _require(
            not self.sim_objects or bool(self.sim_world.objects),
            "sim_objects needs sim_world (profile=sim sets it from conf/world/sim.yaml)",
        )
        _require(
            not self.rollout_policies or self.rollout_model in self.models,
            f"rollout_model={self.rollout_model!r} must be one of the trained models {self.models}",
        )
        _require(
            all(1 <= n <= 8 for n in self.optimal_objects),
            f"optimal_objects must be counts in 1..8 (the search grows fast), got {self.optimal_objects!r}",
        )
        _require(self.optimal_scenes >= 1, f"optimal_scenes must be >= 1, got {self.optimal_scenes!r}")
        episodes = self.rollout_episodes
        if isinstance(episodes, int) and not isinstance(episodes, bool):
            episodes = [episodes] * len(self.rollout_objects)
        _require(
            isinstance(episodes, list)
            and len(episodes) == len(self.rollout_objects)
            and all(isinstance(e, int) and 1 <= e <= MAX_EPISODES for e in episodes),
            f"rollout_episodes must be a count in 1..{MAX_EPISODES} or one per rollout_objects "
            f"({len(self.rollout_objects)}), got {self.rollout_episodes!r}",
        )
        self.rollout_episodes = (
            list(episodes) if isinstance(self.rollout_episodes, list) else self.rollout_episodes
        )
        _require(
            all(m in self.models for m in self.curve_models),
            f"curve_models must be trained models {self.models}, got {self.curve_models!r}",
        )
        _require(
            all(isinstance(g, int) and 10 <= g < self.train_graphs for g in self.curve_graphs),
            f"curve_graphs must be counts in 10..train_graphs-1 ({self.train_graphs - 1}), got {self.curve_graphs!r}",
        )
        _require(
            all(n in self.eval_objects for n in self.curve_objects),
            f"curve_objects must be among eval_objects, got {self.curve_objects!r}",
        )
        _require(
            self.curve_epoch_factor >= 1, f"curve_epoch_factor must be >= 1, got {self.curve_epoch_factor!r}"
        )
        if isinstance(self.train_objects, int) and not isinstance(self.train_objects, bool):
            self.train_objects = [self.train_objects]
        self.train_objects = list(self.train_objects)
        _require(
            len(self.train_objects) > 0
            and all(isinstance(n, int) and 1 <= n <= MAX_OBJECTS for n in self.train_objects),
            f"train_objects must be a count in 1..{MAX_OBJECTS} or a list of them, got {self.train_objects!r}",
        )
        known = {f.name for f in dataclasses.fields(TrainConfig)}
        for key in self.train_options:
            _require(
                key in known and key not in ("data", "seed", "out", "model", "evaluate"),
                f"train_options.{key} is not a `pantry train` option this protocol lets a profile set",
            )
        _require(self.train_graphs >= 10, f"train_graphs must be >= 10, got {self.train_graphs!r}")
        _node_rows(self.train_graphs, max(self.train_objects), "train_graphs")  # per count
        _require(self.eval_graphs >= 1, f"eval_graphs must be >= 1, got {self.eval_graphs!r}")
        for n in self.eval_objects:
            _require(n <= MAX_OBJECTS, f"eval_objects must be <= {MAX_OBJECTS}, got {n!r}")
            _node_rows(self.eval_graphs, n, "eval_graphs")
        for n in self.rollout_objects:
            _require(
                1 <= n <= MAX_OBJECTS,
                f"rollout_objects must be in 1..{MAX_OBJECTS}, got {self.rollout_objects!r}",
            )
        for name in ("train_seed", "eval_seed", "rollout_seed"):
            _require(getattr(self, name) >= 0, f"{name} must be >= 0, got {getattr(self, name)!r}")
        _require(self.batch_size >= 1, f"batch_size must be >= 1, got {self.batch_size!r}")
        _require(0 < self.lr <= MAX_LR, f"lr must be in (0, {MAX_LR:g}], got {self.lr!r}")
        _require(
            self.split in ("graph", "episode"), f"split must be 'graph' or 'episode', got {self.split!r}"
        )
        _require(bool(self.out), "out must name a folder, got an empty path")
        _require(bool(self.data_root), "data_root must name a folder, got an empty path")
        check_grid(self.world, self.expert)
        _require(self.eval_seed != self.train_seed, "eval_seed must differ from train_seed")
        _require(
            all(n >= 1 for n in self.eval_objects), f"eval_objects must be >= 1, got {self.eval_objects!r}"
        )
        for name in self.models:  # each a conf/model/ option, built as `pantry train model=NAME` does
            try:
                model_config(name)
            except PantryError as err:
                raise ValueError(str(err)) from None
        if isinstance(self.seeds, int) and not isinstance(self.seeds, bool):
            _require(self.seeds >= 1, f"seeds must be >= 1 (a count) or a list of seeds, got {self.seeds!r}")
            self.seeds = list(range(self.seeds))
        _require(
            isinstance(self.seeds, list)
            and len(self.seeds) > 0
            and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in self.seeds),
            f"seeds must be a count >= 1 or a non-empty list of seeds >= 0, got {self.seeds!r}",
        )
        _require(len(set(self.seeds)) == len(self.seeds), f"seeds must not repeat, got {self.seeds!r}")
        _require(len(self.seeds) <= MAX_SEEDS, f"seeds must list at most {MAX_SEEDS}, got {len(self.seeds)}")
        _require(1 <= self.epochs <= MAX_EPOCHS, f"epochs must be in 1..{MAX_EPOCHS}, got {self.epochs!r}")
        _require(self.jobs >= 1, f"jobs must be >= 1, got {self.jobs!r}")
        _require(
            len(self.world.objects) > 0, "world.objects is empty: pick a catalog, e.g. world/objects=ycb"
        )
        self._check_model_runs()
        self._check_model_rollouts()

    def _check_model_runs(self) -> None:
        known = {f.name for f in dataclasses.fields(TrainConfig)}
        for name, runs in self.model_runs.items():
            what = f"model_runs.{name}"
            _require(name in self.models, f"{what}: {name!r} is not one of the trained models {self.models}")
            _require(
                isinstance(runs, dict) and set(runs) <= set(MODEL_RUN_KEYS),
                f"{what} takes {', '.join(MODEL_RUN_KEYS)}, got {runs!r}",
            )
            graphs = runs.get("train_graphs", self.train_graphs)
            _require(
                isinstance(graphs, int) and graphs >= 10, f"{what}.train_graphs must be >= 10, got {graphs!r}"
            )
            _node_rows(graphs, max(self.train_objects), f"{what}.train_graphs")
            epochs = runs.get("epochs", self.epochs)
            _require(
                isinstance(epochs, int) and 1 <= epochs <= MAX_EPOCHS,
                f"{what}.epochs must be in 1..{MAX_EPOCHS}, got {epochs!r}",
            )
            seeds = runs.get("seeds", len(self.seeds))
            _require(
                isinstance(seeds, int) and not isinstance(seeds, bool) and 1 <= seeds <= len(self.seeds),
                f"{what}.seeds must be a count in 1..{len(self.seeds)} (the first of `seeds`), got {seeds!r}",
            )
            for key in runs.get("train_options", {}):
                _require(
                    key in known and key not in ("data", "seed", "out", "model", "evaluate"),
                    f"{what}.train_options.{key} is not a `pantry train` option this protocol lets a profile set",
                )
            worlds, share = runs.get("worlds_per_count", 0), runs.get("base_share", 0)
            _require(
                isinstance(worlds, int) and worlds >= 0 and isinstance(share, int) and 0 <= share <= worlds,
                f"{what}: worlds_per_count must be >= 0 and base_share in 0..worlds_per_count, got {worlds!r}, {share!r}",
            )
            curve = runs.get("curve_graphs", self.curve_graphs)
            _require(
                all(isinstance(g, int) and 10 <= g < graphs for g in curve),
                f"{what}.curve_graphs must be counts in 10..{graphs - 1} (below its train_graphs), got {curve!r}",
            )

    def _check_model_rollouts(self) -> None:
        # each (model, policy, count) once: they share one rollout folder
        seen = {(self.rollout_model, p, n) for p in self.rollout_policies for n in self.rollout_objects}
        for i, spec in enumerate(self.model_rollouts):
            what = f"model_rollouts[{i}]"
            _require(
                isinstance(spec, dict) and set(spec) == {"model", "policies", "objects", "episodes"},
                f"{what} takes model, policies, objects and episodes (one per objects entry), got {spec!r}",
            )
            name = spec["model"]
            _require(name in self.models, f"{what}: {name!r} is not one of the trained models {self.models}")
            for policy in spec["policies"]:
                for n in spec["objects"]:
                    _require((name, policy, n) not in seen, f"{what}: {name} {policy} at n={n} comes twice")
                    seen.add((name, policy, n))
            for policy in spec["policies"]:
                PolicyConfig(name=policy)  # names the bad policy
            objects, episodes = list(spec["objects"]), list(spec["episodes"])
            _require(
                all(isinstance(n, int) and 1 <= n <= MAX_OBJECTS for n in objects),
                f"{what}.objects must be counts in 1..{MAX_OBJECTS}, got {objects!r}",
            )
            _require(
                len(episodes) == len(objects)
                and all(isinstance(e, int) and 1 <= e <= MAX_EPISODES for e in episodes),
                f"{what}.episodes must be one count in 1..{MAX_EPISODES} per objects entry, got {episodes!r}",
            )

    def runs_of(self, name: str) -> dict[str, Any]:
        """How model option `name`'s main runs train: train_graphs, epochs, seeds (a list) and
        train_options, the profile's own where model_runs does not change them."""
        runs = self.model_runs.get(name, {})
        return {
            "train_graphs": runs.get("train_graphs", self.train_graphs),
            "epochs": runs.get("epochs", self.epochs),
            "seeds": self.seeds[: runs.get("seeds", len(self.seeds))],
            "train_options": {**self.train_options, **runs.get("train_options", {})},
            "curve_graphs": list(runs.get("curve_graphs", self.curve_graphs)),
            "worlds_per_count": runs.get("worlds_per_count", 0),
            "base_share": runs.get("base_share", 0),
        }


MODEL_RUN_KEYS = (
    "train_graphs",
    "epochs",
    "seeds",
    "train_options",
    "curve_graphs",
    "worlds_per_count",
    "base_share",
)  # ReproduceConfig.model_runs


def variant_world(world: WorldConfig, overrides: dict[str, Any], what: str = "world variant") -> WorldConfig:
    """`world` with `overrides` applied: WorldConfig fields, `catalog` (a conf/world/objects
    option, replacing the objects) and `size_scale` (every object's sizes times it), validated
    as any world is."""
    changes = dict(overrides)
    objects = dict(world.objects)
    if "catalog" in changes:
        path = find_config_dir() / "world" / "objects" / f"{changes.pop('catalog')}.yaml"
        _require(path.is_file(), f"{what}: no catalog {str(path)!r}")
        objects = {
            k: [float(v) for v in size] for k, size in OmegaConf.to_object(OmegaConf.load(path)).items()
        }
    if "size_scale" in changes:
        scale = changes.pop("size_scale")
        _require(
            isinstance(scale, (int, float)) and scale > 0, f"{what}: size_scale must be > 0, got {scale!r}"
        )
        objects = {k: [float(scale) * v for v in size] for k, size in objects.items()}
    known = {f.name for f in dataclasses.fields(WorldConfig)}
    unknown = sorted(set(changes) - known)
    _require(not unknown, f"{what}: {unknown} are not world keys (nor catalog, size_scale)")
    try:
        return dataclasses.replace(world, **changes, objects=objects)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what}: {str(err).splitlines()[0]}") from None


def model_config(option: str, **overrides: Any) -> ModelConfig:
    """The model of `conf/model/<option>.yaml`, exactly as `pantry train model=<option>` builds it."""
    path = find_config_dir() / "model" / f"{option}.yaml"
    if not path.is_file():
        choices = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise PantryError(f"model {option!r} has no config {str(path)!r}; choose one of {choices}")
    try:
        merged = OmegaConf.merge(OmegaConf.structured(ModelConfig), OmegaConf.load(path), overrides)
        return OmegaConf.to_object(merged)
    except (OmegaConfBaseException, ValueError) as err:
        raise PantryError(f"conf/model/{option}.yaml: {str(err).splitlines()[0]}") from None


STAGE_SCHEMAS: dict[str, Any] = {
    "generate": GenerateConfig,
    "merge": MergeConfig,
    "train": TrainConfig,
    "evaluate": EvaluateConfig,
    "rollout": RolloutConfig,
    "report": ReportConfig,
    "reproduce": ReproduceConfig,
}


SWEEP_ID_ENV = "PANTRY_SWEEP_ID"


def sweep_id() -> str:
    """`<date>-<time>-<pid>` of the process that launched the sweep (kept in the environment)."""
    if not os.environ.get(SWEEP_ID_ENV):
        os.environ[SWEEP_ID_ENV] = time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}"
    return os.environ[SWEEP_ID_ENV]


def register_configs() -> None:
    """Register every stage schema under `<stage>_schema` for the root configs' defaults."""
    # `${parent:${out}}` puts a sweep's multirun.yaml beside the runs it launched.
    OmegaConf.register_new_resolver("parent", lambda path: os.path.dirname(str(path)) or ".", replace=True)
    # `${sweep_id:}`: one name per sweep, the same in the launcher and in every worker it starts.
    OmegaConf.register_new_resolver("sweep_id", sweep_id, replace=True)
    # `${rollout_root:${run}}`: a rollout's default `out` sits in its run's folder, else runs/.
    OmegaConf.register_new_resolver("rollout_root", lambda run: str(run) if run else "runs", replace=True)
    store = ConfigStore.instance()
    for stage, schema in STAGE_SCHEMAS.items():
        store.store(name=f"{stage}_schema", node=schema)
