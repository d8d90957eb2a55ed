"""Object poses from a depth image: segment, back-project, fit each box's top face, match.

    estimate = perceive(frames, cameras, sim.table_ids, sizes, belief)
    estimate.pos        # (n, 3) poses in pantry's convention; NaN rows for objects not seen
    estimate.seen       # (n,) bool

Per view, the rendered segmentation splits the image into instances (it stands
in for a learned instance segmenter; the instances carry no object identity
here). Each instance's pixels are back-projected to world points; its top face
is the points within `TOP_BAND` of its highest median; the footprint centre is
the middle of the top face's extent in x and y, and the bottom height is the top
height minus the catalog height of the object it is matched to. Instances are
matched to objects greedily by distance to the robot's belief (where it last
knew them) with a top-height check; an object that matches nothing, or shows
fewer than `MIN_PIXELS` top-face pixels, or whose "top face" is a sliver
(`MIN_FACE_EXTENT`: the upper edge of a side, its top hidden under a box of the
same footprint) or is not level (`LEVEL_SHARE`: the upper edges of two sides, the
same hidden top seen from a corner), is reported missing, never invented.
With two views the per-object estimates of both are averaged.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pantry.sim.camera import NO_BODY, Camera, Frame

TOP_BAND = 0.006  # metres below the top-face height that still count as top face
MIN_PIXELS = 4  # fewer top-face pixels than this: the object counts as not seen
MATCH_RADIUS = 0.08  # metres between a detection and an object's believed footprint centre
HEIGHT_TOL = 0.02  # metres between a detection's top and an object's believed top
# A "top face" narrower than this in x or y is the upper edge of a side face: the top is hidden
# (a box under another of its own footprint), so the object is not seen rather than misplaced.
MIN_FACE_EXTENT = 0.01
# A top face is level: at least LEVEL_SHARE of its band lies within LEVEL_TOL (plus twice the
# configured depth noise) of its height. Where the top is wholly hidden under the box it carries,
# the band holds only the upper parts of two side faces, spread evenly over it (an L of two
# edges, so MIN_FACE_EXTENT does not catch it): its "top" was 10-25 mm low and the belief looped.
LEVEL_TOL = 0.0015
LEVEL_SHARE = 0.5


@dataclass
class Estimate:
    pos: np.ndarray  # (n, 3), NaN where not seen
    seen: np.ndarray  # (n,) bool
    extent: np.ndarray  # (n, 2) observed top-face extent in x and y (less than the size: partly hidden)
    pixels: np.ndarray  # (n,) top-face pixels used
    time: float  # seconds spent


@dataclass
class Detection:
    centre: np.ndarray  # (2,) footprint centre estimate
    top: float  # top-face height
    extent: np.ndarray  # (2,) observed top-face extent
    pixels: int


def detect(frame: Frame, camera: Camera, background: set[int]) -> list[Detection]:
    """One detection per segmented instance that is not table or arm."""
    seg = frame.segmentation
    keep = (frame.depth > 0) & (seg != NO_BODY) & ~np.isin(seg, list(background))
    points = camera.back_project(frame.depth, keep)  # row-major order, as np.nonzero gives
    labels = seg[keep]
    order = np.argsort(labels, kind="stable")
    labels, points = labels[order], points[order]
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]]) if len(labels) else np.array([], int)
    out = []
    for group in np.split(points, starts[1:]) if len(labels) else []:
        if len(group) < MIN_PIXELS:
            continue
        top = float(np.quantile(group[:, 2], 0.9))  # robust to noise spikes and edge pixels
        face = group[np.abs(group[:, 2] - top) <= max(TOP_BAND, 3 * _noise_floor(group))]
        if len(face) < MIN_PIXELS:
            continue
        top = float(np.median(face[:, 2]))
        noise = camera.cfg.depth_noise * float(np.median(np.linalg.norm(face - camera.eye, axis=1)))
        if np.mean(np.abs(face[:, 2] - top) <= LEVEL_TOL + 2 * noise) < LEVEL_SHARE:
            continue  # no level face: side faces only, the top is hidden
        lo, hi = np.quantile(face[:, :2], 0.02, axis=0), np.quantile(face[:, :2], 0.98, axis=0)
        if np.any(hi - lo < MIN_FACE_EXTENT):
            continue
        out.append(Detection((lo + hi) / 2, top, hi - lo, len(face)))
    return out


def _noise_floor(points: np.ndarray) -> float:
    """A rough spread of the highest points' heights (grows with depth noise)."""
    z = np.sort(points[:, 2])[-max(3, len(points) // 5) :]
    return float(np.std(z))


def match(detections: list[Detection], sizes: np.ndarray, belief: np.ndarray) -> list[int | None]:
    """For each object, the index of its detection (or None): greedy by distance to the belief."""
    n = len(belief)
    believed_top = belief[:, 2] + sizes[:, 2]
    pairs = []
    for d, det in enumerate(detections):
        for i in range(n):
            gap = float(np.linalg.norm(det.centre - belief[i, :2]))
            if gap <= MATCH_RADIUS and abs(det.top - believed_top[i]) <= HEIGHT_TOL:
                pairs.append((gap, i, d))
    assigned: list[int | None] = [None] * n
    used: set[int] = set()
    for _, i, d in sorted(pairs):
        if assigned[i] is None and d not in used:
            assigned[i] = d
            used.add(d)
    return assigned


def perceive(
    frames: list[Frame], cameras: list[Camera], background: set[int], sizes: np.ndarray, belief: np.ndarray
) -> Estimate:
    """The objects' poses as the cameras see them (see the module docstring)."""
    clock = time.perf_counter()
    n = len(sizes)
    total = np.zeros((n, 3))
    weight = np.zeros(n)
    pixels = np.zeros(n, dtype=np.int64)
    extent = np.zeros((n, 2))
    for frame, camera in zip(frames, cameras):
        detections = detect(frame, camera, background)
        for i, d in enumerate(match(detections, sizes, belief)):
            if d is None:
                continue
            det = detections[d]
            total[i] += [det.centre[0], det.centre[1], det.top - sizes[i, 2]]
            weight[i] += 1
            pixels[i] += det.pixels
            extent[i] = np.maximum(extent[i], det.extent)
    seen = weight > 0
    pos = np.full((n, 3), np.nan)
    pos[seen] = total[seen] / weight[seen, None]
    return Estimate(pos, seen, extent, pixels, time.perf_counter() - clock)
