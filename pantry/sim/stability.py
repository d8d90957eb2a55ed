"""Whether a configuration stands up under gravity: the physical support rule.

pantry's world (DESIGN.md section 2) lets an object rest on another when its
footprint centre lies inside the carrier's top face. Physics asks more: the centre
of mass of everything carried by an object's top face must lie over that face, or
the stack tips. A tall box near the edge of a small carrier, with another box on it,
passes the world's rule and falls over in the simulator; the sim loop skips such
scenes and counts them (`scenes_unstable`) instead of blaming the arm.
"""

from __future__ import annotations

import numpy as np

from pantry.world.geometry import box_corners, rests_on


def support_margins(pos: np.ndarray, sizes: np.ndarray) -> list[tuple[float, int, int]]:
    """(margin, i, j) for every object i resting on j, smallest margin first.

    `margin` is how far inside j's top face the centre of mass of i and everything
    above i lies (negative: outside, so the stack tips). Uniform density: mass is
    proportional to volume.
    """
    lo, hi = box_corners(pos, sizes)
    on = rests_on(lo, hi)  # [a, b]: a rests on b
    mass = np.prod(sizes, axis=1)
    centre = pos + np.stack([np.zeros(len(pos)), np.zeros(len(pos)), sizes[:, 2] / 2], axis=1)

    def carried(i: int, seen: frozenset = frozenset()) -> list[int]:
        out = [i]
        for k in np.flatnonzero(on[:, i]):
            if int(k) not in seen:
                out += carried(int(k), seen | {i})
        return out

    margins = []
    for i, j in np.argwhere(on):
        group = carried(int(i))
        com = (mass[group, None] * centre[group]).sum(axis=0) / mass[group].sum()
        inside = np.minimum(com[:2] - lo[j, :2], hi[j, :2] - com[:2]).min()
        margins.append((float(inside), int(i), int(j)))
    return sorted(margins)


def stands(pos: np.ndarray, sizes: np.ndarray, margin: float = 0.0) -> bool:
    """Whether every carried stack's centre of mass is at least `margin` inside its carrier's top."""
    margins = support_margins(np.asarray(pos, float), np.asarray(sizes, float))
    return not margins or margins[0][0] >= margin
