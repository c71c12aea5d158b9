"""Elevation mapping from a depth camera, in the manner of ETH's elevation_mapping (thesis Ch. 2).

Pure: arrays in, arrays out, time stamps as arguments. Modules:

- :mod:`~runtime.mapping.config` - parameters with elevation_mapping / thesis defaults;
- :mod:`~runtime.mapping.projection` - depth image -> map points + height variances;
- :mod:`~runtime.mapping.grid` - the raw map's layers in a circular buffer;
- :mod:`~runtime.mapping.fusion` - per-point Kalman / multi-height fusion (the hot path);
- :mod:`~runtime.mapping.fused` - deterministic map (h, h_min, h_max);
- :mod:`~runtime.mapping.visibility` - ray-traced clean-up on a snapshot;
- :mod:`~runtime.mapping.safe_zone` - fill the unseen cells under the feet;
- :mod:`~runtime.mapping.mapper` - :class:`ElevationMapper`, the whole pipeline.
"""

from runtime.mapping.config import MappingConfig, SafeZoneConfig, SensorConfig
from runtime.mapping.fused import FusedMap, fuse_map
from runtime.mapping.mapper import ElevationMapper, FrameReport, MapperCounters, grid_map_of
from runtime.mapping.projection import CameraIntrinsics, CameraPose, MeasuredPoints
from runtime.mapping.safe_zone import apply_safe_zone
from runtime.mapping.visibility import CleanupResult, VisibilitySnapshot, visibility_cleanup

__all__ = [
    "CameraIntrinsics",
    "CameraPose",
    "CleanupResult",
    "ElevationMapper",
    "FrameReport",
    "FusedMap",
    "MapperCounters",
    "MappingConfig",
    "MeasuredPoints",
    "SafeZoneConfig",
    "SensorConfig",
    "VisibilitySnapshot",
    "apply_safe_zone",
    "fuse_map",
    "grid_map_of",
    "visibility_cleanup",
]
