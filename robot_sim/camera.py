"""A simulated ASUS Xtion Pro depth camera (structured light, PrimeSense PS1080).

Numbers from ``shared/reference/nao-xtion-elevation-mapping-facts.md`` (part B):

* 640 x 480 (VGA, default) or 320 x 240 (QVGA); fx = fy = 570.3422 px, depth
  principal point (314.5, 235.5) at VGA (OpenNI2 defaults), scaled by width/640.
* Valid range 0.5 m to 3.5 m (thesis Ch. 2.2); outside it, or no return: 0.
* uint16 millimetres of z-depth (along the optical axis), like the OpenNI2 driver.
* Noise: lateral jitter of the sampling position (sigma 0.8 px, Nguyen et al.),
  axial sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m (Nguyen et al. 2012), then
  disparity quantisation to 1/8 px with a 0.075 m projector baseline, all from a
  seeded generator so frames are reproducible.

Poses are of the optical frame: z along the view, x right, y down (ROS
convention), as a position [m] and a 3x3 rotation (world from camera).

Rendering uses pybullet's EGL plugin (software OpenGL here) where it loads in
the client, else pybullet's tiny renderer, announced once in the log.

Typical use::

    camera = XtionCamera(seed=1)
    frame = camera.capture(client, pose)             # a pybullet client with a world
    frame = render_scenario_depth(scenario, pose)    # a fresh world, no robot
"""

from __future__ import annotations

import logging
import math
import pkgutil
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from protocol.scenario import Scenario
from robot_sim.world import build_world

log = logging.getLogger(__name__)

FOCAL_VGA = 570.3422  # [px] fx = fy at 640 x 480
CX_VGA, CY_VGA = 314.5, 235.5  # [px] depth principal point at 640 x 480
BASELINE = 0.075  # [m] projector-camera baseline
MIN_RANGE, MAX_RANGE = 0.5, 3.5  # [m]
NEAR, FAR = 0.05, 6.0  # [m] render clip planes (wider than the valid range)
RESOLUTIONS = {"vga": (640, 480), "qvga": (320, 240)}


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the depth image (no distortion)."""

    width: int
    height: int
    fx: float  # [px]
    fy: float  # [px]
    cx: float  # [px]
    cy: float  # [px]

    @classmethod
    def xtion(cls, resolution: str = "vga") -> Intrinsics:
        """The Xtion's default depth intrinsics at ``"vga"`` or ``"qvga"``."""
        if resolution not in RESOLUTIONS:
            raise ValueError(f"resolution must be one of {sorted(RESOLUTIONS)}, got "
                             f"{resolution!r}")
        width, height = RESOLUTIONS[resolution]
        scale = width / 640.0
        return cls(width, height, FOCAL_VGA * scale, FOCAL_VGA * scale,
                   CX_VGA * scale, CY_VGA * scale)

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraPose:
    """Optical-frame pose in the world: position [m], rotation (world from camera)."""

    position: np.ndarray
    rotation: np.ndarray

    @classmethod
    def looking(cls, position: np.ndarray | list[float], yaw: float, pitch_down: float,
                ) -> CameraPose:
        """A camera at ``position``, heading ``yaw``, tilted ``pitch_down`` below level [rad]."""
        cy, sy = math.cos(yaw), math.sin(yaw)
        cp, sp = math.cos(pitch_down), math.sin(pitch_down)
        forward = np.array([cy * cp, sy * cp, -sp])
        right = np.array([sy, -cy, 0.0])
        down = np.cross(forward, right)
        return cls(np.asarray(position, dtype=np.float64),
                   np.column_stack([right, down, forward]))


@dataclass(frozen=True)
class DepthImage:
    """One depth frame: uint16 millimetres (0 = no return), intrinsics and camera pose."""

    depth_mm: np.ndarray
    intrinsics: Intrinsics
    pose: CameraPose
    t: float = 0.0  # [s] capture time

    def depth_m(self) -> np.ndarray:
        """Depth in metres as float32, NaN where there is no return."""
        out = self.depth_mm.astype(np.float32) / 1000.0
        out[self.depth_mm == 0] = np.nan
        return out

    def points_camera(self) -> np.ndarray:
        """Valid pixels back-projected to the camera frame, shape (N, 3) [m]."""
        v, u = np.nonzero(self.depth_mm)
        z = self.depth_mm[v, u].astype(np.float64) / 1000.0
        k = self.intrinsics
        return np.column_stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z])

    def points_world(self) -> np.ndarray:
        """Valid pixels back-projected to the world, shape (N, 3) [m]."""
        return self.points_camera() @ self.pose.rotation.T + self.pose.position


def projection_matrix(k: Intrinsics, near: float = NEAR, far: float = FAR) -> list[float]:
    """OpenGL projection (column-major, as pybullet takes it) for pinhole intrinsics.

    Pixel (u, v) with its centre at integer coordinates and v down the image
    maps to u = fx x / z + cx, v = fy y / z + cy in the optical frame.
    """
    w, h = k.width, k.height
    p = np.zeros((4, 4))
    p[0, 0] = 2.0 * k.fx / w
    p[0, 2] = 1.0 - 2.0 * (k.cx + 0.5) / w
    p[1, 1] = 2.0 * k.fy / h
    p[1, 2] = 2.0 * (k.cy + 0.5) / h - 1.0
    p[2, 2] = -(far + near) / (far - near)
    p[2, 3] = -2.0 * far * near / (far - near)
    p[3, 2] = -1.0
    return [float(v) for v in p.T.reshape(-1)]


def view_matrix(pose: CameraPose) -> list[float]:
    """The pybullet view matrix for an optical-frame pose (z forward, y down)."""
    eye = pose.position
    forward = pose.rotation[:, 2]
    up = -pose.rotation[:, 1]
    return list(pb.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist()))


_RENDERERS: dict[int, int] = {}  # pybullet client -> renderer flag


def renderer_for(client: int) -> int:
    """The renderer to use in ``client``; loads the EGL plugin if the client is still empty.

    The EGL plugin only sees bodies created after it loads, so call this
    right after connecting, before building the world (``prepare_rendering``).
    A client that already holds bodies gets the tiny renderer.
    """
    if client in _RENDERERS:
        return _RENDERERS[client]
    renderer = pb.ER_TINY_RENDERER
    reason = "eglRenderer module not found"
    loader = pkgutil.get_loader("eglRenderer")
    if pb.getNumBodies(physicsClientId=client) > 0:
        reason = "the client already had bodies (EGL must load before the world is built)"
    elif loader is not None:
        filename = loader.get_filename()  # type: ignore[attr-defined]
        plugin = pb.loadPlugin(filename, "_eglRendererPlugin", physicsClientId=client)
        if plugin >= 0:
            renderer = pb.ER_BULLET_HARDWARE_OPENGL
        else:
            reason = "the EGL plugin did not load"
    if renderer == pb.ER_TINY_RENDERER:
        log.warning("depth camera: %s; falling back to pybullet's tiny renderer "
                    "(about 90 ms per VGA frame)", reason)
    else:
        log.info("depth camera: pybullet EGL renderer loaded")
    _RENDERERS[client] = renderer
    return renderer


def prepare_rendering(client: int, use_egl: bool = True) -> int:
    """Choose the renderer of a freshly connected client (before any body is added)."""
    if not use_egl:
        _RENDERERS[client] = pb.ER_TINY_RENDERER
        log.info("depth camera: pybullet's tiny renderer")
        return pb.ER_TINY_RENDERER
    return renderer_for(client)


def forget_client(client: int) -> None:
    """Drop the renderer choice of a disconnected client (ids are reused)."""
    _RENDERERS.pop(client, None)


@dataclass
class XtionCamera:
    """ASUS Xtion Pro-like depth camera.

    Attributes:
        resolution: ``"vga"`` (640 x 480) or ``"qvga"`` (320 x 240).
        seed: Seed of the noise generator (frames are reproducible).
        noise: False gives the ideal depth (still range-limited and in mm).
        lateral_sigma_px: Jitter of the sampling position [px].
        min_range: Nearest valid depth [m].
        max_range: Farthest valid depth [m].
        use_egl: Use pybullet's EGL renderer (True), the tiny renderer (False), or
            choose (None): EGL at VGA, tiny at QVGA, the faster of the two with
            software GL on these CPUs (EGL has a large fixed cost per frame).
    """

    resolution: str = "vga"
    seed: int = 0
    noise: bool = True
    lateral_sigma_px: float = 0.8
    min_range: float = MIN_RANGE
    max_range: float = MAX_RANGE
    use_egl: bool | None = None
    intrinsics: Intrinsics = field(init=False)
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.intrinsics = Intrinsics.xtion(self.resolution)
        self._rng = np.random.default_rng(self.seed)

    @property
    def egl_wanted(self) -> bool:
        """Whether this camera asks for the EGL renderer (see ``use_egl``)."""
        return self.use_egl if self.use_egl is not None else self.resolution == "vga"

    def render_true_depth(self, client: int, pose: CameraPose) -> np.ndarray:
        """Noise-free z-depth [m] (float64, ``inf`` = no return) seen from ``pose``."""
        k = self.intrinsics
        renderer = _RENDERERS.get(client)
        if renderer is None:
            renderer = prepare_rendering(client, self.egl_wanted)
        _, _, _, zbuf, _ = pb.getCameraImage(
            k.width, k.height, view_matrix(pose), projection_matrix(k), renderer=renderer,
            flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
        d = np.reshape(np.asarray(zbuf, dtype=np.float64), (k.height, k.width))
        z = FAR * NEAR / (FAR - (FAR - NEAR) * d)
        z[d >= 1.0 - 1e-7] = np.inf
        return z

    def measure(self, true_depth: np.ndarray) -> np.ndarray:
        """Turn an ideal z-depth image [m] into an Xtion reading (uint16 mm, 0 = none)."""
        z = np.asarray(true_depth, dtype=np.float32)
        h, w = z.shape
        if self.noise:
            rng = self._rng
            # lateral: each pixel reads the scene a fraction of a pixel away
            jitter = rng.standard_normal((2, h, w), dtype=np.float32)
            jitter *= np.float32(self.lateral_sigma_px)
            np.rint(jitter, out=jitter)
            rows = jitter[0].astype(np.int32)
            cols = jitter[1].astype(np.int32)
            rows += np.arange(h, dtype=np.int32)[:, None]
            cols += np.arange(w, dtype=np.int32)[None, :]
            np.clip(rows, 0, h - 1, out=rows)
            np.clip(cols, 0, w - 1, out=cols)
            rows *= w
            rows += cols
            sampled = np.take(z.ravel(), rows.ravel())
        else:
            sampled = z.ravel()
        finite = np.flatnonzero(np.isfinite(sampled))
        zf = sampled[finite]
        if self.noise:
            sigma = zf - np.float32(0.4)  # axial sigma(z) [m] (Nguyen et al. 2012)
            sigma *= sigma
            sigma *= np.float32(0.0019)
            sigma += np.float32(0.0012)
            zf = zf + self._rng.standard_normal(zf.shape, dtype=np.float32) * sigma
            # disparity f b / z in 1/8 px steps (PS1080 sub-pixel resolution)
            fb8 = np.float32(self.intrinsics.fx * BASELINE * 8.0)
            steps = fb8 / np.maximum(zf, np.float32(1e-6))
            np.rint(steps, out=steps)
            np.maximum(steps, np.float32(1.0), out=steps)
            zf = fb8 / steps
        valid = (zf >= self.min_range) & (zf <= self.max_range)
        out = np.zeros(h * w, dtype=np.uint16)
        out[finite[valid]] = np.rint(zf[valid] * np.float32(1000.0)).astype(np.uint16)
        return out.reshape(h, w)

    def capture(self, client: int, pose: CameraPose, t: float = 0.0) -> DepthImage:
        """Render the world of ``client`` from ``pose`` and return a noisy frame."""
        depth = self.measure(self.render_true_depth(client, pose))
        return DepthImage(depth_mm=depth, intrinsics=self.intrinsics, pose=pose, t=t)


def render_scenario_depth(scenario: Scenario, pose: CameraPose,
                          camera: XtionCamera | None = None) -> DepthImage:
    """Capture one frame of a scenario's terrain (no robot) from an arbitrary pose."""
    with ScenarioCamera(scenario, camera) as world:
        return world.capture(pose)


class ScenarioCamera:
    """A pybullet world of one scenario's terrain (no robot), kept for many captures."""

    def __init__(self, scenario: Scenario, camera: XtionCamera | None = None) -> None:
        """Build the terrain in a private DIRECT client."""
        self.camera = camera or XtionCamera()
        self.client = pb.connect(pb.DIRECT)
        prepare_rendering(self.client, self.camera.egl_wanted)
        build_world(self.client, scenario)

    def capture(self, pose: CameraPose, t: float = 0.0) -> DepthImage:
        """One noisy frame from ``pose``."""
        return self.camera.capture(self.client, pose, t)

    def close(self) -> None:
        """Disconnect the private client."""
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            forget_client(self.client)
            self.client = -1

    def __enter__(self) -> ScenarioCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
