"""Random valid configurations and scenes (DESIGN.md section 2, "Sampling").

Many configurations are sampled at once: object i is placed in every
configuration of a batch together, each configuration retrying until its
placement holds. The randomness of a scene is a fixed-size table of uniform
numbers (`draws_per_scene`), so a scene depends only on its own numbers, never
on which scenes shared its batch; tries beyond the table come from a per-scene
source (`more`), which is rarely needed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pantry.config import WorldConfig
from pantry.errors import PantryError
from pantry.world.geometry import TOL, box_corners, footprint_gap, intersects, side_cover
from pantry.world.scene import Scene, Table

_MIRRORED = [1, 0, 3, 2]  # the sides (+x, -x, +y, -y) seen from the other box of a pair
TRIES_DRAWN = 32  # placement tries per object in a scene's table of numbers; most need one or two
PER_TRY = 4  # numbers per try: stack or not, which carrier, x, y

# more(config, count): `count` further uniform numbers for configuration `config` of a batch
MoreUniforms = Callable[[int, int], np.ndarray]


def table_from_config(cfg: WorldConfig) -> Table:
    return Table(cfg.width, cfg.depth, cfg.staging_depth, cfg.gripper_clearance)


def draws_per_scene(n_objects: int) -> int:
    """How many uniform numbers one scene takes: object types, then start and goal tries."""
    return n_objects + 2 * n_objects * TRIES_DRAWN * PER_TRY


def place_batch(
    tries: np.ndarray,
    sizes: np.ndarray,
    cfg: WorldConfig,
    more: MoreUniforms,
    stack_inset: float = 0.0,
    stack_within: bool = False,
) -> np.ndarray:
    """Poses (C, n, 3) for C configurations of boxes `sizes` (C, n, 3), placed one by one.

    `tries` (C, n, TRIES_DRAWN, PER_TRY) holds each configuration's numbers for
    each object's first tries. Each try goes, with probability `p_stack`, on a
    random placed object with nothing on it whose stack is below `max_levels`,
    otherwise on the table; it is rejected when it leaves the work area,
    intersects a placed object, stands closer than `min_gap` to an object on the
    table, or leaves any object surrounded. After `max_attempts` rejected tries
    for one object the work area counts as too small and PantryError is raised,
    so sampling always terminates.
    """
    n_configs, n = sizes.shape[:2]
    pos = np.zeros((n_configs, n, 3))
    lo = np.zeros((n_configs, n, 3))
    hi = np.zeros((n_configs, n, 3))
    level = np.zeros((n_configs, n), dtype=np.int64)  # 1 on the table, 2 on one object, ...
    covered = np.zeros((n_configs, n), dtype=bool)  # something already rests on it
    sides = np.zeros((n_configs, n, 4), dtype=bool)  # the sides of each box the others block
    for i in range(n):
        pending = np.arange(n_configs)
        for attempt in range(cfg.max_attempts):
            if attempt < tries.shape[2]:
                u = tries[pending, i, attempt]  # (P, 4)
            else:
                u = np.stack([more(int(c), PER_TRY) for c in pending])
            accepted = _try_place(
                i, pending, u, sizes, pos, lo, hi, level, covered, sides, cfg, stack_inset, stack_within
            )
            pending = pending[~accepted]
            if not len(pending):
                break
        else:
            raise PantryError(
                f"could not place object {i + 1} of {n} after {cfg.max_attempts} tries: the "
                f"{cfg.width} x {cfg.depth} m work area is too small for {n} objects of these sizes"
            )
    return pos


def _try_place(
    i: int,
    rows: np.ndarray,
    u: np.ndarray,
    sizes: np.ndarray,
    pos: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    level: np.ndarray,
    covered: np.ndarray,
    sides: np.ndarray,
    cfg: WorldConfig,
    stack_inset: float = 0.0,
    stack_within: bool = False,
) -> np.ndarray:
    """One try at object i in configurations `rows`; stores the accepted ones, returns which.

    `sides` (C, n, 4) holds which sides of each placed box the other placed boxes block
    (`side_cover`), kept up to date here, so that whether a try leaves anyone surrounded
    takes the new box's pairs with the placed ones, not all pairs again.

    `stack_inset` > 0 keeps a stacked box's footprint centre that far inside its
    carrier's top (at most to the carrier's middle): the simulated rollout's margin
    for physics, which tips a box balanced on the edge that the world's rule admits.
    `stack_within` keeps a stacked box's whole footprint on its carrier's top (a
    try on a carrier too small for it is rejected): nothing overhangs, so nothing
    stands under a box but its carrier, where a gripper from above cannot reach.
    """
    size = sizes[rows, i]  # (P, 3)
    placed_lo, placed_hi, placed_pos = lo[rows, :i], hi[rows, :i], pos[rows, :i]  # (P, i, 3)
    carrier = np.full(len(rows), -1)
    if i > 0:
        tops = ~covered[rows, :i] & (level[rows, :i] < cfg.max_levels)  # (P, i)
        count = tops.sum(axis=1)
        stack = (u[:, 0] < cfg.p_stack) & (count > 0)
        pick = np.minimum(np.floor(u[:, 1] * count), count - 1)  # the pick-th open top
        chosen = np.argmax(np.cumsum(tops, axis=1) > pick[:, None], axis=1)
        carrier = np.where(stack, chosen, -1)
    on = carrier >= 0
    c = np.maximum(carrier, 0)
    c_lo = (
        np.take_along_axis(placed_lo, c[:, None, None], axis=1)[:, 0] if i > 0 else np.zeros((len(rows), 3))
    )
    c_hi = (
        np.take_along_axis(placed_hi, c[:, None, None], axis=1)[:, 0] if i > 0 else np.zeros((len(rows), 3))
    )
    fits = np.ones(len(rows), dtype=bool)
    if stack_within:  # the centre's range shrinks by half the box: its footprint stays on the top
        half = size[:, :2] / 2
        c_lo = np.concatenate([c_lo[:, :2] + half, c_lo[:, 2:]], axis=1)
        c_hi = np.concatenate([c_hi[:, :2] - half, c_hi[:, 2:]], axis=1)
        fits = ~on | np.all(c_lo[:, :2] <= c_hi[:, :2] + TOL, axis=1)
    if stack_inset > 0:  # the plain world's arithmetic stays untouched (same scenes, same bits)
        # Footprint only: the carrier's top height (c_hi's z) is where the box stands.
        middle = (c_lo[:, :2] + c_hi[:, :2]) / 2
        c_lo = np.concatenate([np.minimum(c_lo[:, :2] + stack_inset, middle), c_lo[:, 2:]], axis=1)
        c_hi = np.concatenate([np.maximum(c_hi[:, :2] - stack_inset, middle), c_hi[:, 2:]], axis=1)
    # numpy's uniform(low, high) is low + (high - low) * u; the same arithmetic here.
    half_x, half_y = size[:, 0] / 2, size[:, 1] / 2
    x_low = np.where(on, c_lo[:, 0], half_x)
    x_high = np.where(on, c_hi[:, 0], cfg.width - half_x)
    y_low = np.where(on, c_lo[:, 1], half_y)
    y_high = np.where(on, c_hi[:, 1], cfg.depth - half_y)
    pose = np.stack(
        [
            x_low + (x_high - x_low) * u[:, 2],
            y_low + (y_high - y_low) * u[:, 3],
            np.where(on, c_hi[:, 2], 0.0),
        ],
        axis=-1,
    )
    new_lo, new_hi = box_corners(pose, size)  # (P, 3)
    ok = (
        fits
        & (new_lo[:, 0] >= -TOL)
        & (new_lo[:, 1] >= -TOL)
        & (new_hi[:, 0] <= cfg.width + TOL)
        & (new_hi[:, 1] <= cfg.depth + TOL)
    )
    if i > 0:
        ok &= ~intersects(new_lo[:, None], new_hi[:, None], placed_lo, placed_hi).any(axis=1)
        on_floor = np.abs(placed_pos[..., 2]) <= TOL  # (P, i)
        gaps = footprint_gap(new_lo[:, None], new_hi[:, None], placed_lo, placed_hi)  # (P, i)
        ok &= on | ~np.any(on_floor & (gaps < cfg.min_gap - TOL), axis=1)
    own = np.zeros((len(rows), 4), dtype=bool)  # the new box's sides the placed ones block
    by_new = np.zeros((len(rows), i, 4), dtype=bool)  # the placed boxes' sides the new one blocks
    if ok.any() and i > 0:
        # Nobody may end up surrounded, the new box included (`surrounded` of all the boxes).
        cand = np.flatnonzero(ok)
        c_lo, c_hi = new_lo[cand, None], new_hi[cand, None]  # (K, 1, 3)
        cover = side_cover(c_lo, c_hi, placed_lo[cand], placed_hi[cand], cfg.gripper_clearance)[:, 0]
        own[cand] = cover.any(axis=1)  # (K, 4)
        # Side cover is symmetric: j blocks side +x of the new box exactly when the new box
        # blocks side -x of j (the same overlaps, the same gap), so the cover of the placed
        # boxes by the new one is `cover` with each axis's two sides swapped.
        by_new[cand] = cover[..., _MIRRORED]  # (K, i, 4)
        trapped = own[cand].all(axis=-1) | (sides[rows[cand], :i] | by_new[cand]).all(axis=-1).any(axis=1)
        ok[cand] = ~trapped
    done = rows[ok]
    sides[done, :i] |= by_new[ok]
    sides[done, i] = own[ok]
    pos[done, i], lo[done, i], hi[done, i] = pose[ok], new_lo[ok], new_hi[ok]
    stacked = ok & on
    level[done, i] = 1
    level[rows[stacked], i] = level[rows[stacked], carrier[stacked]] + 1
    covered[rows[stacked], carrier[stacked]] = True
    return ok


def sample_scenes(
    uniforms: np.ndarray,
    n_objects: int,
    cfg: WorldConfig,
    more: MoreUniforms,
    stack_inset: float = 0.0,
    stack_within: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(type codes (S, n), sizes (S, n, 3), start (S, n, 3), goal (S, n, 3)) of S scenes.

    Scene s draws everything from `uniforms[s]` (`draws_per_scene(n)` numbers):
    first its object types (uniform over the catalog, codes index `cfg.objects`),
    then its start and goal configurations, independently. `more(s, k)` gives
    scene s further numbers for tries past its table (start and goal alike).
    """
    cfg = cfg.sized_for(n_objects)  # world=table_large: the work area grows with the count
    n_scenes, n = len(uniforms), n_objects
    names = list(cfg.objects)
    catalog = np.array([cfg.objects[t] for t in names], dtype=np.float64).reshape(len(names), 3)
    codes = np.minimum(np.floor(uniforms[:, :n] * len(names)).astype(np.int64), len(names) - 1)
    sizes = catalog[codes]  # (S, n, 3)
    tries = uniforms[:, n:].reshape(n_scenes * 2, n, TRIES_DRAWN, PER_TRY)  # start, goal of each scene
    poses = place_batch(
        tries, np.repeat(sizes, 2, axis=0), cfg, lambda c, k: more(c // 2, k), stack_inset, stack_within
    )
    return codes, sizes, poses[0::2], poses[1::2]


def sample_configuration(rng: np.random.Generator, sizes: np.ndarray, cfg: WorldConfig) -> np.ndarray:
    """Poses (n, 3) for boxes of `sizes`, placed one by one in the work area (see `place_batch`)."""
    sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 3)
    tries = rng.random((1, len(sizes), TRIES_DRAWN, PER_TRY))
    return place_batch(tries, sizes[None], cfg, lambda _, k: rng.random(k))[0]


def sample_scene(
    rng: np.random.Generator,
    n_objects: int,
    cfg: WorldConfig,
    stack_inset: float = 0.0,
    stack_within: bool = False,
) -> Scene:
    """A scene of `n_objects` catalog objects with independent start and goal configurations.

    `stack_inset`, `stack_within`: see `_try_place` (0 and False, the world's own rule,
    everywhere but the simulator).
    """
    cfg = cfg.sized_for(n_objects)  # world=table_large: the work area grows with the count
    uniforms = rng.random((1, draws_per_scene(n_objects)))
    codes, sizes, start, goal = sample_scenes(
        uniforms, n_objects, cfg, lambda _, k: rng.random(k), stack_inset, stack_within
    )
    names = list(cfg.objects)
    types = [names[k] for k in codes[0]]
    return Scene(types, sizes[0], start[0], goal[0], table_from_config(cfg))


def sample_scenes_seeded(
    seeds: list,
    n_objects: int,
    cfg: WorldConfig,
    stack_inset: float = 0.0,
    stack_within: bool = False,
) -> list[Scene]:
    """`sample_scene(numpy.random.default_rng(seed), ...)` for every seed, sampled side by side.

    Each scene takes its numbers from its own generator in the order `sample_scene` does
    (its table of uniforms, then any further tries), and a scene never depends on the
    others of its batch, so the scenes are those of `sample_scene`, bit for bit.
    """
    if not seeds:
        return []
    cfg = cfg.sized_for(n_objects)
    rngs = [np.random.default_rng(seed) for seed in seeds]
    uniforms = np.stack([rng.random(draws_per_scene(n_objects)) for rng in rngs])
    codes, sizes, start, goal = sample_scenes(
        uniforms, n_objects, cfg, lambda s, k: rngs[s].random(k), stack_inset, stack_within
    )
    names = list(cfg.objects)
    table = table_from_config(cfg)
    return [
        Scene([names[k] for k in codes[s]], sizes[s], start[s], goal[s], table) for s in range(len(seeds))
    ]
