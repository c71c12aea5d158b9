"""What the robot sees: depth frames and the elevation map made of them.

See ``protocol.message_base`` for what they share and SPEC.md for the wire form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.errors import ProtocolError
from protocol.fields import (
    Array,
    Float,
    Int,
    Nullable,
    Str,
    wire,
)
from protocol.mapfile import GridMap
from protocol.message_base import (
    F32,
    F64,
    MAP_LAYER,
    MAX_ID_LEN,
    MAX_IMAGE_SIDE,
    QUAT,
    STAMP_NS,
    VEC3,
    Message,
    check_quaternion,
    register,
)


@register
@dataclass(kw_only=True, eq=False)
class DepthFrame(Message):
    """One depth image of the head camera (ASUS Xtion Pro: 640 x 480 at 30 Hz).

    The camera frame is the optical frame: x right, y down, z forward (RDF).
    A pixel (u, v) with depth d [m] is at ((u - cx) d / fx, (v - cy) d / fy, d)
    in it (u, v: column, row; pixel centres at integers).

    Rules: ``depth`` has shape [height, width] (the error names ``depth``);
    ``camera_orientation`` is a unit quaternion.

    Attributes:
        width: Image width [px], 1 to 2048.
        height: Image height [px], 1 to 2048.
        fx: Focal length along x [px].
        fy: Focal length along y [px].
        cx: Principal point x [px].
        cy: Principal point y [px].
        depth: Depth along the optical axis [mm], uint16 [height, width]; 0 = no return.
        camera_position: Optical frame origin in the world [3] [m], from the
            robot's state estimate (not ground truth).
        camera_orientation: Optical frame orientation in the world,
            quaternion (x, y, z, w) [4].
        capture_stamp_ns: Capture time [ns] on the robot's clock: ``RobotState.tick``
            x the control period (0.01 s), the clock of ``BasePose.tick``, so the
            frame pairs with the pose estimated at that tick.
    """

    width: int = wire(Int(ge=1, le=MAX_IMAGE_SIDE))
    height: int = wire(Int(ge=1, le=MAX_IMAGE_SIDE))
    fx: float = wire(Float(gt=0.0, le=1e5))
    fy: float = wire(Float(gt=0.0, le=1e5))
    cx: float = wire(Float(ge=-1e5, le=1e5))
    cy: float = wire(Float(ge=-1e5, le=1e5))
    depth: npt.NDArray[np.uint16] = wire(
        Array("uint16", ("height", "width"), max_size=MAX_IMAGE_SIDE * MAX_IMAGE_SIDE))
    camera_position: F64 = wire(VEC3)
    camera_orientation: F64 = wire(QUAT)
    capture_stamp_ns: int = wire(STAMP_NS)

    def validate(self, where: str) -> None:
        """The image has the declared shape; the orientation is a unit quaternion."""
        shape = np.shape(self.depth)
        if shape != (self.height, self.width):
            raise ProtocolError(f"shape {shape} differs from (height, width) = "
                                f"({self.height}, {self.width})", field=f"{where}.depth")
        check_quaternion(self.camera_orientation, f"{where}.camera_orientation")

    def depth_m(self) -> F32:
        """Depth image in metres (float32, NaN where there is no return)."""
        metres = self.depth.astype(np.float32) * np.float32(1e-3)
        metres[self.depth == 0] = np.nan
        return metres


@register
@dataclass(kw_only=True, eq=False)
class ElevationMap(Message):
    """An elevation map: the same fields as the DESIGN 4.1 ``.npz`` file.

    Rules, checked in this order: ``elevation`` has at least one cell;
    ``variance``, ``min`` and ``max``, when present, have its shape (the error
    names the layer); ``variance`` is not negative. NaN marks an unknown cell;
    infinity is refused.

    Attributes:
        elevation: Heights [ny, nx] [m], float32, NaN = unknown.
        resolution: Cell edge [m].
        origin: World (x, y) [2] [m] of the outer corner of cell [0, 0]; cell
            [iy, ix] covers x in [ox + ix*res, ox + (ix+1)*res), same for y.
        variance: Optional height variance [ny, nx] [m^2].
        min: Optional lower height bound [ny, nx] [m].
        max: Optional upper height bound [ny, nx] [m].
        frame: Frame the map is expressed in.
    """

    elevation: F32 = wire(MAP_LAYER)
    resolution: float = wire(Float(gt=0.0, le=100.0))
    origin: F64 = wire(Array("float64", (2,), max_size=2))
    variance: F32 | None = wire(Nullable(MAP_LAYER), default=None)
    min: F32 | None = wire(Nullable(MAP_LAYER), default=None)
    max: F32 | None = wire(Nullable(MAP_LAYER), default=None)
    frame: str = wire(Str(max_len=MAX_ID_LEN), default="world")

    def validate(self, where: str) -> None:
        """The grid is non-empty and every layer has its shape; variance is not negative."""
        shape = np.shape(self.elevation)
        if shape[0] < 1 or shape[1] < 1:
            raise ProtocolError(f"must not be empty, got shape {shape}",
                                field=f"{where}.elevation")
        for name in ("variance", "min", "max"):
            layer = getattr(self, name)
            if layer is not None and np.shape(layer) != shape:
                raise ProtocolError(f"shape {np.shape(layer)} differs from elevation "
                                    f"{shape}", field=f"{where}.{name}")
        if self.variance is not None and bool((np.asarray(self.variance) < 0.0).any()):
            raise ProtocolError("must not be negative", field=f"{where}.variance")

    def to_grid(self, *, copy: bool = False) -> GridMap:
        """The map as a :class:`protocol.mapfile.GridMap`.

        Args:
            copy: Copy the layers (writable) instead of sharing them (a decoded
                message's arrays are read-only views).
        """
        def layer(values: np.ndarray | None) -> np.ndarray | None:
            return None if values is None or not copy else np.array(values, dtype=np.float32)

        elevation = np.array(self.elevation, dtype=np.float32) if copy else self.elevation
        return GridMap(elevation=elevation,
                       resolution=self.resolution,
                       origin=np.array(self.origin, dtype=np.float64) if copy else self.origin,
                       variance=layer(self.variance) if copy else self.variance,
                       min=layer(self.min) if copy else self.min,
                       max=layer(self.max) if copy else self.max, frame=self.frame)

    @classmethod
    def from_grid(cls, grid: GridMap) -> ElevationMap:
        """The message carrying ``grid`` (arrays shared where their dtype fits)."""
        def layer(value: np.ndarray | None) -> F32 | None:
            return None if value is None else np.asarray(value, dtype=np.float32)

        return cls(elevation=np.asarray(grid.elevation, dtype=np.float32),
                   resolution=float(grid.resolution),
                   origin=np.asarray(grid.origin, dtype=np.float64),
                   variance=layer(grid.variance), min=layer(grid.min), max=layer(grid.max),
                   frame=grid.frame)


__all__ = ["DepthFrame", "ElevationMap"]
