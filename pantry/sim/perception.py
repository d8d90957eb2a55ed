"""Object poses from depth images, found afresh every time: segment, fit top faces, identify.

    estimate = perceive(frames, cameras, background, sizes, prior)
    estimate.pos, estimate.yaw   # (n, 3) poses in pantry's convention, (n,) yaw; NaN where not seen
    estimate.seen                # (n,) bool

Nothing here reads a pose from the simulator. Per view, the rendered segmentation
splits the image into instances: it stands in for a learned instance segmenter, and
its ids group pixels and nothing else (an id is never taken for an object). Each
instance's pixels are back-projected to world points and its top face fitted: the
points within `LEVEL_TOL` (plus twice the depth noise) of its highest level, which
must cover an area, not lines (`_filled`: the upper edges of side faces are lines); the
face's yaw is read from the sides of its outline (`_fit_yaw`), its extent and
centre (2-98 % quantiles) in that turned frame. An instance with no level face is
the carrier of a box covering its top: its sides reach up to that top; a side facing
the camera is seen whole, so the centre lies half the catalog size beyond it; along
an axis where neither side is seen it stands under the box above it (sampled stacks
keep the top box's footprint on the carrier).

Identity comes from the catalog, the sizes of the scene's objects, which the robot
knows: a detection fits object i when its top minus i's height lands on a support
(the table, or the top of a detection under it), and its face is no larger than
i's footprint (a partly hidden face is smaller). `prior` (where the robot last had
each object, or where it just put it; NaN: unknown) breaks ties between look-alikes
and nothing else. One global assignment (`scipy.optimize.linear_sum_assignment`)
gives each detection at most one object and each object at most one detection.

A face partly hidden behind a nearer box is anchored at its edge that is seen: the
centre is that edge less half the catalog size. An object matched in no view is
reported missing, never invented. With several views, an object's estimates are averaged.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import ConvexHull, QhullError

from pantry.sim.camera import NO_BODY, PIXEL_U, PIXEL_V, Camera, Frame

MIN_PIXELS = 4  # fewer top-face pixels than this: the instance is ignored
# A "top face" narrower than this in x or y is the upper edge of a side face (under depth noise
# that edge's points spread 1-1.5 cm across it): the top is hidden. The narrowest catalog box is 28 mm.
MIN_FACE_EXTENT = 0.02
# The top face: the points within LEVEL_TOL (plus twice the depth noise) of the highest level. A
# hidden top's "face" is then the upper edges of its sides: lines, which `_filled` rejects.
LEVEL_TOL = 0.0015
# A top face fills its rectangle: at least FILL_SHARE of its FILL_CELL cells hold a point (pixels
# are 4-5 mm apart on the table; the upper bands of two side faces fill an L of thin strips).
FILL_CELL = 0.008
FILL_SHARE = 0.5
MIN_INNER = 2  # or at least this many cells with four face neighbours (a U or L of wide strips)
# A face this much longer (in variance) than wide takes its yaw from its principal axis: every
# point counts, where a hull's short sides alias to the pixel rows (4-5 mm a pixel on the table).
ELONGATED = 1.5
WHOLE_FILL = 0.85  # ...when its points fill this share of their rectangle (seen whole, not an L or U)
YAW_BIN = np.radians(2.0)  # hull edges this close in direction vote together
YAW_CANDIDATES = 3  # strongest directions tried against the points' rectangle
YAW_AREA_MARGIN = 0.03  # a weaker direction wins only with a rectangle this much smaller
HEIGHT_GATE = 0.015  # metres: a detection's bottom further than this from every support fits nothing
SIZE_GATE = 0.015  # metres: a face this much larger than a footprint is not that object's
DEFICIT_WEIGHT = 0.1  # cost per metre of face smaller than the footprint (it may be partly hidden)
PRIOR_WEIGHT = 0.05  # cost per metre from the prior: decides between look-alikes, never over size
EDGE_PROBE = 0.008  # metres beyond a face's edge probed for a nearer box hiding it
UNFIT = 1e3  # cost of a pair outside the gates
SIDE_MARGIN = 0.01  # metres: a camera this far beyond a box's side sees that side face


@dataclass
class Estimate:
    pos: np.ndarray  # (n, 3), NaN where not seen
    yaw: np.ndarray  # (n,) radians from axis-aligned, in [-pi/4, pi/4); NaN where not seen
    seen: np.ndarray  # (n,) bool
    extent: np.ndarray  # (n, 2) observed top-face extent along the face's axes (the size: none hidden)
    pixels: np.ndarray  # (n,) top-face pixels used
    time: float  # seconds spent
    # (n,) metres the centre may be off because part of the face was not seen (`_pose`); 0: anchored
    uncertainty: np.ndarray | None = None


@dataclass
class Detection:
    centre: np.ndarray  # (2,) footprint centre of the observed face, world x, y
    yaw: float  # radians in [-pi/4, pi/4): the face's axes are this turn from world x, y
    top: float  # top-face height
    extent: np.ndarray  # (2,) observed face extent along its axes
    lo: np.ndarray  # (2,) the face's 2 % quantile along its axes (face frame, about the origin)
    hi: np.ndarray  # (2,) its 98 % quantile
    hidden: np.ndarray  # (2, 2) bool: [axis, low / high edge] hidden behind a nearer box
    pixels: int
    level: bool  # False: no level top face (a carrier under a box of its footprint)
    eye: np.ndarray | None = None  # (2,) the camera's x, y: which side faces it could see


def _axes(yaw: float) -> np.ndarray:
    """(2, 2) rows: the face's first and second axis in world x, y."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s], [-s, c]])


def _fit_yaw(xy: np.ndarray) -> float:
    """The face's turn in [-pi/4, pi/4): a long face's principal axis, else the sides of its outline.

    A squarish face's hull: each edge votes for its direction folded to a quarter turn, weighing by its length; the
    strongest direction wins unless one of the next (a face partly covered by the box on it has
    hull edges across the covered part too) gives a clearly smaller 2-98 % rectangle of the points;
    and it is refined as the length-weighted mean of the edges within YAW_BIN of it.
    """
    centred = xy - xy.mean(axis=0)
    values, vectors = np.linalg.eigh(centred.T @ centred / len(xy))
    if values[1] >= ELONGATED * values[0] and _share_filled(centred @ vectors) >= WHOLE_FILL:
        # A long face seen whole (it fills its rectangle, no L or U of a face partly covered):
        # its principal axis, from every point.
        long_axis = vectors[:, 1]
        return float((np.arctan2(long_axis[1], long_axis[0]) + np.pi / 4) % (np.pi / 2) - np.pi / 4)
    try:
        hull = xy[ConvexHull(xy).vertices]  # counter-clockwise
    except QhullError:  # all points on a line: no area to read a turn from
        return 0.0
    edges = np.roll(hull, -1, axis=0) - hull
    length = np.linalg.norm(edges, axis=1)
    folded = (np.arctan2(edges[:, 1], edges[:, 0]) + np.pi / 4) % (np.pi / 2) - np.pi / 4

    def gap(a: np.ndarray, b: float) -> np.ndarray:  # on the quarter-turn circle
        return np.abs((a - b + np.pi / 4) % (np.pi / 2) - np.pi / 4)

    votes = np.array([length[gap(folded, a) <= YAW_BIN].sum() for a in folded])
    candidates = folded[np.argsort(-votes, kind="stable")[:YAW_CANDIDATES]]
    area = [np.prod(np.diff(np.quantile(xy @ _axes(a).T, [0.02, 0.98], axis=0), axis=0)) for a in candidates]
    # The strongest direction, unless another's rectangle is clearly smaller (a small turn barely
    # changes the area, and the quantiles' own scatter would decide).
    best = float(
        candidates[0] if min(area) >= (1 - YAW_AREA_MARGIN) * area[0] else candidates[int(np.argmin(area))]
    )
    near = gap(folded, best) <= YAW_BIN
    offset = (folded[near] - best + np.pi / 4) % (np.pi / 2) - np.pi / 4
    best += float((length[near] * offset).sum() / length[near].sum())
    return float((best + np.pi / 4) % (np.pi / 2) - np.pi / 4)


def top_face(points: np.ndarray, tol: float) -> tuple[np.ndarray, float]:
    """The points level with the highest (within `tol` of the 98th height percentile, refined
    once about their median) and that height. Where no point lies that close to the percentile (a
    few stray high points above a lower body), the face is empty and the height the percentile."""
    top = float(np.quantile(points[:, 2], 0.98))
    face = points[:0]
    for _ in range(2):
        near = points[np.abs(points[:, 2] - top) <= tol]
        if not len(near):  # the median of nothing is NaN (and numpy's "Mean of empty slice")
            break
        face, top = near, float(np.median(near[:, 2]))
    return face, top


def detect(frame: Frame, camera: Camera, background: set[int]) -> list[Detection]:
    """One detection per segmented instance that is not table or arm (see the module docstring)."""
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
        # The top face: the points level with the highest (within LEVEL_TOL plus twice the depth
        # noise's std at the object's range), refined once about their median.
        noise = camera.cfg.depth_noise * float(np.median(np.linalg.norm(group - camera.eye, axis=1)))
        tol = LEVEL_TOL + 2 * noise
        face, top = top_face(group, tol)
        level = len(face) >= MIN_PIXELS
        if level:
            yaw = _fit_yaw(face[:, :2])
            uv = face[:, :2] @ _axes(yaw).T
            lo, hi = np.quantile(uv, 0.02, axis=0), np.quantile(uv, 0.98, axis=0)
            level = bool(np.all(hi - lo >= MIN_FACE_EXTENT)) and _filled(uv, lo, hi)
        if not level:  # sides only: where they stand, up to the hidden top
            yaw, lo, hi = (
                0.0,
                np.quantile(group[:, :2], 0.02, axis=0),
                np.quantile(group[:, :2], 0.98, axis=0),
            )
            top = float(np.quantile(group[:, 2], 0.98))
        centre = ((lo + hi) / 2) @ _axes(yaw)
        hidden = _hidden_edges(frame, camera, yaw, lo, hi, top) if level else np.zeros((2, 2), bool)
        out.append(
            Detection(centre, yaw, top, hi - lo, lo, hi, hidden, len(face), level, camera.eye[:2].copy())
        )
    return out


def _hidden_edges(
    frame: Frame, camera: Camera, yaw: float, lo: np.ndarray, hi: np.ndarray, top: float
) -> np.ndarray:
    """[axis, low / high]: whether the face's edge there borders a nearer box that may hide more of it.

    A point EDGE_PROBE beyond the edge's middle, at the face's height, is projected into the image:
    where the pixel there shows a body nearer the camera than that point, the face may go on
    behind it; where it shows the table or something further, the edge is the face's own.
    """
    axes = _axes(yaw)
    mid = (lo + hi) / 2
    out = np.zeros((2, 2), dtype=bool)
    for a in range(2):
        for side, edge in enumerate((lo[a] - EDGE_PROBE, hi[a] + EDGE_PROBE)):
            uv = mid.copy()
            uv[a] = edge
            point = np.array([*(uv @ axes), top])
            u, v = camera.project(point[None])[0]
            col, row = round(u - PIXEL_U), round(v - PIXEL_V)  # the pixel sampled nearest (camera.py)
            if not (0 <= row < frame.depth.shape[0] and 0 <= col < frame.depth.shape[1]):
                continue
            depth = float(frame.depth[row, col])
            along = float((point - camera.eye) @ camera.rotation[:, 2])
            out[a, side] = frame.segmentation[row, col] != NO_BODY and 0 < depth < along - 0.005
    return out


def _share_filled(uv: np.ndarray) -> float:
    """The share of FILL_CELL cells of the points' bounding rectangle that hold a point."""
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    cells = np.maximum(np.ceil((hi - lo) / FILL_CELL).astype(int), 1)
    index = np.clip(((uv - lo) / FILL_CELL).astype(int), 0, cells - 1)
    return len(np.unique(index[:, 0] * cells[1] + index[:, 1])) / float(cells[0] * cells[1])


def _filled(uv: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether the face's points cover an area, not lines: a seen top fills its rectangle, or (a
    box on it hiding its middle) holds cells whose four neighbours are all face; the upper bands of
    two sides (a hidden top seen from a corner) are an L of strips a cell or two thick."""
    cells = np.maximum(np.ceil((hi - lo) / FILL_CELL).astype(int), 1)
    index = np.clip(((uv - lo) / FILL_CELL).astype(int), 0, cells - 1)
    grid = np.zeros(cells + 2, dtype=bool)
    grid[index[:, 0] + 1, index[:, 1] + 1] = True
    if grid.sum() >= FILL_SHARE * cells[0] * cells[1]:
        return True
    inner = grid[1:-1, 1:-1] & grid[:-2, 1:-1] & grid[2:, 1:-1] & grid[1:-1, :-2] & grid[1:-1, 2:]
    return int(inner.sum()) >= MIN_INNER


def _under(upper: Detection, lower: Detection, reach: float) -> bool:
    """Whether `upper`'s centre lies over `lower`: within its face (plus 2 cm), or, where its top is
    hidden and only sides are seen, within `reach` (the largest catalog footprint) of them."""
    uv = (upper.centre - lower.centre) @ _axes(lower.yaw).T  # in the lower face's frame
    half = (lower.hi - lower.lo) / 2 + (0.02 if lower.level else reach)
    return bool(np.all(np.abs(uv) <= half))


def _supports(detections: list[Detection], reach: float) -> list[np.ndarray]:
    """Per detection, the heights it may stand on: the table, and the tops of detections under its centre."""
    out = []
    for d in detections:
        levels = [0.0]
        for other in detections:
            if other is not d and other.top < d.top - 0.005 and _under(d, other, reach):
                levels.append(other.top)
        out.append(np.array(levels))
    return out


def _fit_cost(detections: list[Detection], sizes: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """(detections, objects): how badly each detection fits each catalog object (UNFIT: not at all)."""
    supports = _supports(detections, float(sizes[:, :2].max()))
    cost = np.full((len(detections), len(sizes)), UNFIT)
    for d, det in enumerate(detections):
        bottom = det.top - sizes[:, 2]  # (n,) where each object's bottom would be
        height = np.abs(bottom[:, None] - supports[d][None]).min(axis=1)
        # A face (or, seen by its sides only, a footprint) larger than i's is not i's; a smaller
        # face may be partly hidden, so it costs a little (a whole can's face prefers the can).
        excess = np.clip(det.extent[None] - sizes[:, :2], 0.0, None).max(axis=1)
        deficit = np.clip(sizes[:, :2] - det.extent[None], 0.0, None).sum(axis=1) if det.level else 0.0
        fits = (height <= HEIGHT_GATE) & (excess <= SIZE_GATE)
        implied = np.column_stack([np.broadcast_to(det.centre, (len(sizes), 2)), bottom])  # (n, 3)
        near = np.linalg.norm(prior - implied, axis=1)  # with the height: look-alikes stacked
        near = np.where(np.isnan(near), 0.0, near)
        cost[d] = np.where(fits, height + excess + DEFICIT_WEIGHT * deficit + PRIOR_WEIGHT * near, UNFIT)
    return cost


def identify(detections: list[Detection], sizes: np.ndarray, prior: np.ndarray) -> list[int | None]:
    """For each object, the index of its detection (or None): one global assignment by fit."""
    assigned: list[int | None] = [None] * len(sizes)
    if not detections:
        return assigned
    cost = _fit_cost(detections, sizes, prior)
    for d, i in zip(*linear_sum_assignment(cost)):
        if cost[d, i] < UNFIT:
            assigned[i] = int(d)
    return assigned


def _pose(det: Detection, size: np.ndarray, carrier: Detection | None) -> tuple[np.ndarray, float, float]:
    """(x, y, bottom z), yaw and the centre's uncertainty (metres) of the object `det` shows, of
    catalog `size`. The uncertainty is half the part of the face not seen along each axis where
    no seen edge anchors it (the centre may lie anywhere in that span), combined over both axes."""
    if not det.level and carrier is not None:  # under the box above, seen by its sides
        # A side facing the camera is seen whole: its edge is the box's, and the centre lies half
        # the catalog size beyond it; along an axis where the camera sees neither side, the box
        # stands under the one it carries (sampled stacks keep that footprint on the carrier).
        centre = carrier.centre.copy()
        loose = np.zeros(2)
        for a in range(2):
            if det.eye[a] < det.lo[a] - SIDE_MARGIN:
                centre[a] = det.lo[a] + size[a] / 2
            elif det.eye[a] > det.hi[a] + SIDE_MARGIN:
                centre[a] = det.hi[a] - size[a] / 2
            else:  # somewhere under the box it carries
                loose[a] = max(0.0, size[a] - carrier.extent[a]) / 2
        return np.array([*centre, det.top - size[2]]), carrier.yaw, float(np.linalg.norm(loose))
    uv = (det.lo + det.hi) / 2
    loose = np.zeros(2)
    axis_size = size[:2]  # the face's first axis is the one nearest world x (|yaw| < 45 degrees)
    for a in range(2):
        short = axis_size[a] - det.extent[a] > 0.004  # more than a pixel of the face not seen
        low, high = det.hidden[a]
        if short and high and not low:  # the low edge is the face's own
            uv[a] = det.lo[a] + axis_size[a] / 2
        elif short and low and not high:
            uv[a] = det.hi[a] - axis_size[a] / 2
        elif short:
            loose[a] = (axis_size[a] - det.extent[a]) / 2
    return np.array([*(uv @ _axes(det.yaw)), det.top - size[2]]), det.yaw, float(np.linalg.norm(loose))


def perceive(
    frames: list[Frame],
    cameras: list[Camera],
    background: set[int],
    sizes: np.ndarray,
    prior: np.ndarray | None = None,
) -> Estimate:
    """The objects' poses as the cameras see them (see the module docstring)."""
    clock = time.perf_counter()
    n = len(sizes)
    prior = np.full((n, 3), np.nan) if prior is None else np.asarray(prior, float)
    total, yaw_total = np.zeros((n, 3)), np.zeros(n)
    weight = np.zeros(n)
    pixels = np.zeros(n, dtype=np.int64)
    extent = np.zeros((n, 2))
    uncertainty = np.zeros(n)
    for frame, camera in zip(frames, cameras):
        detections = detect(frame, camera, background)
        assigned = identify(detections, sizes, prior)
        owner = {d: i for i, d in enumerate(assigned) if d is not None}
        for i, d in enumerate(assigned):
            if d is None:
                continue
            det = detections[d]
            carrier = _covering(det, detections, owner, sizes) if not det.level else None
            if not det.level and carrier is None:
                continue  # sides with nothing on them: not where its top is
            pose, yaw, loose = _pose(det, sizes[i], carrier)
            uncertainty[i] = loose if weight[i] == 0 else min(uncertainty[i], loose)
            total[i] += pose
            yaw_total[i] += yaw
            weight[i] += 1
            pixels[i] += det.pixels
            extent[i] = np.maximum(extent[i], det.extent if det.level else 0.0)
    seen = weight > 0
    pos = np.full((n, 3), np.nan)
    yaw = np.full(n, np.nan)
    pos[seen] = total[seen] / weight[seen, None]
    yaw[seen] = yaw_total[seen] / weight[seen]
    return Estimate(pos, yaw, seen, extent, pixels, time.perf_counter() - clock, uncertainty)


def _covering(
    det: Detection, detections: list[Detection], owner: dict[int, int], sizes: np.ndarray
) -> Detection | None:
    """The identified level detection resting on `det`'s hidden top (its bottom at det's top), if any."""
    best, gap = None, 0.01
    for d, other in enumerate(detections):
        if other is det or not other.level or d not in owner:
            continue
        bottom = other.top - sizes[owner[d], 2]
        if _under(other, det, float(sizes[:, :2].max())) and abs(bottom - det.top) < gap:
            best, gap = other, abs(bottom - det.top)
    return best
