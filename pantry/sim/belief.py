"""The planner's reading of measured poses: a configuration pantry's world rules can plan on.

    pos = plan_view(measured, sizes, goal, table, accept_tol)

pantry's world compares poses to 1e-6 (an object is at its goal, rests on another,
touches a neighbour), no sensor does. Three readings turn measurements into such a
configuration, each small and stated, and none of them takes a pose from anywhere
but the measurement:

- heights onto supports: a measured height within `SUPPORT_TOL` of the table or of
  the top of a box under the footprint centre (within `CARRIER_MARGIN` of its
  footprint) is put on it, and the centre into the carrier's footprint;
- at the goal: an object measured within `accept_tol` (Euclidean, `sim.accept_tol`,
  smaller than the verdict's `sim.goal_tol`) of its goal is read as at its goal:
  the planner's decision "done" needs a tolerance, and this is it. Where part of
  the object's top face was not seen and no seen edge anchors its centre, the
  tolerance widens by that uncertainty, never beyond the verdict's `goal_tol`. A
  reading further off is the reading, however near the goal it is;
- touching, not overlapping: two boxes whose measured footprints overlap by less
  than `OVERLAP_TOL` (flush neighbours, read a millimetre into each other) are moved
  apart along the axis of least overlap, the one not at its goal moving (both
  halfway where neither or both are), and footprints are kept on the table.
"""

from __future__ import annotations

import numpy as np

from pantry.world import Table

SUPPORT_TOL = 0.015  # metres between a measured height and a support's top read as resting on it (perception's HEIGHT_GATE)
CARRIER_MARGIN = 0.01  # metres a footprint centre may read outside its carrier and still rest on it
OVERLAP_TOL = 0.006  # metres of measured overlap read as flush neighbours (more is left as measured)
ROUNDS = 8  # passes of pushing apart (each pass settles the pairs it finds)
APART = 1e-7  # metres left between pushed-apart faces (the world's touching tolerance is 1e-9)


def on_supports(pos: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Heights on the table or on the top of the box under each footprint centre, centres on carriers."""
    out = pos.copy()
    for i in np.argsort(pos[:, 2], kind="stable"):
        if out[i, 2] <= SUPPORT_TOL:
            out[i, 2] = 0.0
            continue
        tops = out[:, 2] + sizes[:, 2]
        half = sizes[:, :2] / 2
        under = (np.abs(out[:, :2] - out[i, :2]) <= half + CARRIER_MARGIN).all(axis=1)
        under[i] = False
        candidates = np.flatnonzero(under & (np.abs(tops - out[i, 2]) <= SUPPORT_TOL))
        if len(candidates):
            c = candidates[np.argmin(np.abs(tops[candidates] - out[i, 2]))]
            out[i, 2] = tops[c]
            out[i, :2] = np.clip(out[i, :2], out[c, :2] - half[c], out[c, :2] + half[c])
    return out


def _apart(pos: np.ndarray, sizes: np.ndarray, fixed: np.ndarray, table: Table) -> np.ndarray:
    """Flush neighbours read into each other pushed apart; footprints kept on the table."""
    out = pos.copy()
    half = sizes / 2
    for _ in range(ROUNDS):
        moved = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                zi, zj = (out[i, 2], out[i, 2] + sizes[i, 2]), (out[j, 2], out[j, 2] + sizes[j, 2])
                if min(zi[1], zj[1]) - max(zi[0], zj[0]) <= 1e-9:
                    continue  # one above the other
                depth = half[i, :2] + half[j, :2] - np.abs(out[i, :2] - out[j, :2])
                if (depth <= 0).any() or depth.min() > OVERLAP_TOL:
                    continue
                axis = int(np.argmin(depth))
                sign = 1.0 if out[i, axis] >= out[j, axis] else -1.0
                push = depth[axis] + APART
                share_i = 0.5 if fixed[i] == fixed[j] else (0.0 if fixed[i] else 1.0)
                out[i, axis] += sign * push * share_i
                out[j, axis] -= sign * push * (1.0 - share_i)
                moved = True
        lo = half[:, :2]
        hi = np.array([table.width, table.total_depth]) - half[:, :2]
        out[:, :2] = np.clip(out[:, :2], lo, hi)
        if not moved:
            break
    return out


def plan_view(
    measured: np.ndarray,
    sizes: np.ndarray,
    goal: np.ndarray,
    table: Table,
    accept_tol: float,
    uncertainty: np.ndarray | None = None,
    cap: float | None = None,
) -> np.ndarray:
    """(n, 3) the configuration the planner is given for `measured` (see the module docstring).

    `uncertainty` (n,) widens each object's acceptance by what its measurement cannot tell (a
    partly hidden face, perception's `Estimate.uncertainty`), never beyond `cap` (the verdict's
    goal_tol): re-placing a box whose reading is that uncertain would only read it the same again.
    """
    pos = on_supports(np.asarray(measured, float), sizes)
    accept = np.full(len(pos), accept_tol) if uncertainty is None else accept_tol + np.asarray(uncertainty)
    if cap is not None:
        accept = np.minimum(accept, max(cap, accept_tol))
    at_goal = np.linalg.norm(pos - goal, axis=1) <= accept
    pos[at_goal] = goal[at_goal]
    pos = _apart(pos, sizes, at_goal, table)
    return on_supports(pos, sizes)
