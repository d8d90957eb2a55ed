"""A pinhole camera over the table: depth and segmentation rendered on the CPU.

    camera = Camera(cfg.sim.camera)
    frame = camera.render(sim.client, rng)     # Frame: depth (H, W) metres, segmentation (H, W) body ids, rgb

Conventions. Pixel (u, v) is column u, row v of the continuous image plane whose
principal point is (W / 2, H / 2). ER_TINY_RENDERER samples each pixel at a corner,
not its centre: its ray passes through (u + PIXEL_U, v + PIXEL_V), measured against
a hand-derived ray-plane intersection in tests/sim/test_perception.py. The
camera frame is OpenCV's (x right, y down, z forward), which foxglove's
CameraCalibration and rerun's Pinhole expect. `depth` is the distance along the
optical axis (z in the camera frame), 0 where nothing was seen or a pixel dropped out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantry.config import CameraConfig
from pantry.sim.bullet import p

NO_BODY = -1  # segmentation value of background pixels
PIXEL_U, PIXEL_V = 0.0, 1.0  # where in pixel (u, v) the renderer's ray passes (GL rows run bottom-up)


@dataclass
class Frame:
    """One rendered view."""

    depth: np.ndarray  # (H, W) float32 metres along the optical axis; 0 = no reading
    segmentation: np.ndarray  # (H, W) int32 body ids, NO_BODY for nothing
    render_time: float  # seconds in the renderer
    rgb: np.ndarray | None = None  # (H, W, 3) uint8, the colour image (no noise: noise is depth's)


class Camera:
    """Intrinsics and pose of one view, and its renderer."""

    def __init__(self, cfg: CameraConfig, mirrored: bool = False) -> None:
        self.cfg = cfg
        self.width, self.height = cfg.width, cfg.height
        eye, target = np.array(cfg.eye, float), np.array(cfg.target, float)
        if mirrored:  # the second view: the same camera reflected through the target's y
            eye[1] = 2 * target[1] - eye[1]
        self.eye, self.target = eye, target
        forward = (target - eye) / np.linalg.norm(target - eye)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        self.rotation = np.stack([right, down, forward], axis=1)  # world-from-camera, OpenCV axes
        self.fy = (self.height / 2) / np.tan(np.radians(cfg.fov_y) / 2)
        self.fx = self.fy  # square pixels: PyBullet's aspect is width / height
        self.cx, self.cy = self.width / 2, self.height / 2
        up = -down
        self._view = p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())
        self._proj = p.computeProjectionMatrixFOV(cfg.fov_y, self.width / self.height, cfg.near, cfg.far)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix (continuous pixel coordinates)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def render(self, client: int, rng: np.random.Generator | None = None) -> Frame:
        """Depth and segmentation now, with the configured noise and dropout (drawn from `rng`)."""
        import time

        clock = time.perf_counter()
        _, _, colour, buffer, seg = p.getCameraImage(
            self.width,
            self.height,
            self._view,
            self._proj,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK * 0,
            physicsClientId=client,
        )
        elapsed = time.perf_counter() - clock
        buffer = np.asarray(buffer, dtype=np.float64).reshape(self.height, self.width)
        seg = np.asarray(seg, dtype=np.int32).reshape(self.height, self.width)
        near, far = self.cfg.near, self.cfg.far
        depth = far * near / (far - (far - near) * buffer)  # OpenGL's non-linear buffer to metres
        depth[seg < 0] = 0.0
        if rng is not None and self.cfg.depth_noise > 0:
            depth = depth + rng.normal(0.0, 1.0, depth.shape) * self.cfg.depth_noise * depth
        if rng is not None and self.cfg.dropout > 0:
            depth[rng.random(depth.shape) < self.cfg.dropout] = 0.0
        rgb = np.asarray(colour, dtype=np.uint8).reshape(self.height, self.width, 4)[:, :, :3].copy()
        return Frame(depth.astype(np.float32), seg, elapsed, rgb)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(m, 2) continuous pixel coordinates (u, v) of world points (m, 3); and depths via back_project's inverse."""
        cam = (np.asarray(points, float) - self.eye) @ self.rotation  # (m, 3) camera frame
        return np.stack(
            [self.fx * cam[:, 0] / cam[:, 2] + self.cx, self.fy * cam[:, 1] / cam[:, 2] + self.cy], axis=1
        )

    def sees(self, points: np.ndarray) -> np.ndarray:
        """(m,) whether each world point lies inside the image, between the near and far planes."""
        cam = (np.asarray(points, float) - self.eye) @ self.rotation
        ahead = (cam[:, 2] > self.cfg.near) & (cam[:, 2] < self.cfg.far)
        uv = self.project(points)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= self.width) & (uv[:, 1] >= 0) & (uv[:, 1] <= self.height)
        return ahead & inside

    def back_project(self, depth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """(m, 3) world points of the pixels in `mask` (default: all with a reading)."""
        valid = depth > 0 if mask is None else mask & (depth > 0)
        v, u = np.nonzero(valid)
        z = depth[v, u].astype(np.float64)
        cam = np.stack(
            [(u + PIXEL_U - self.cx) / self.fx * z, (v + PIXEL_V - self.cy) / self.fy * z, z], axis=1
        )
        return cam @ self.rotation.T + self.eye
