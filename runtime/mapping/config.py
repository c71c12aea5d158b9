"""Parameters of the elevation mapper, with elevation_mapping / thesis defaults.

Sources (see ``shared/reference/nao-xtion-elevation-mapping-facts.md``):

- map and fusion values: compiled-in defaults of ANYbotics' elevation_mapping
  (``ElevationMapping.cpp``, section C1), except the map size (4 m x 4 m here,
  the issue's benchmark size) and ``scanning_duration`` (one frame period of a
  30 Hz camera, as the elevation_mapping README advises; see below);
- sensor noise: the Nguyen et al. structured-light profile shipped with
  elevation_mapping (``kinect_nguyen_et_al.yaml``, section B4/B5), the closest
  profile to the Xtion (same PS1080 core);
- depth range: the thesis' Xtion working range 0.5 m - 3.5 m (Ch. 2.2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocol.errors import ConfigError
from runtime.config import param

MOTION_MODES = ("robot-centric", "world-fixed")


@dataclass
class SensorConfig:
    """Structured-light sensor model (elevation_mapping StructuredLightSensorProcessor).

    sigma_normal = a + b (z - c)^2 + d z^e and sigma_lateral = lateral_factor z,
    with z the depth along the optical axis.
    """

    normal_factor_a: float = param(0.0012, unit="m", ge=0.0, doc="axial noise constant")
    normal_factor_b: float = param(0.0019, unit="1/m", ge=0.0, doc="axial noise quadratic term")
    normal_factor_c: float = param(0.4, unit="m", ge=0.0, doc="axial noise minimum distance")
    normal_factor_d: float = param(0.0, unit="m^(1-e)", ge=0.0, doc="axial noise power term")
    normal_factor_e: float = param(1.0, unit="-", doc="axial noise power exponent")
    lateral_factor: float = param(0.001376915, unit="-", ge=0.0,
                                  doc="lateral sigma per metre of depth")
    cutoff_min_depth: float = param(0.5, unit="m", ge=0.0, doc="pass-through lower depth")
    cutoff_max_depth: float = param(3.5, unit="m", gt=0.0, doc="pass-through upper depth")
    ignore_points_above: float | None = param(None, unit="m",
                                              doc="drop points higher than this (map z)")
    ignore_points_below: float | None = param(None, unit="m",
                                              doc="drop points lower than this (map z)")

    def validate(self) -> None:
        """Raise ConfigError when the depth window is empty."""
        if self.cutoff_max_depth <= self.cutoff_min_depth:
            raise ConfigError(f"must exceed cutoff_min_depth ({self.cutoff_min_depth} m), "
                              f"got {self.cutoff_max_depth} m", field="cutoff_max_depth")


@dataclass
class SafeZoneConfig:
    """The patch under and around the feet that the head camera cannot see (thesis 2.3).

    The zone is a rectangle in the frame of the feet midpoint (x along the mean
    foot yaw): every cell in it takes the height of the nearer foot. Cells
    already known keep their value unless ``overwrite_known`` is set (the soles
    themselves are always written: the feet stand there).
    """

    enabled: bool = param(True, doc="fill the safe zone in the planning map")
    sole_length: float = param(0.15, unit="m", gt=0.0, doc="sole box length (x)")
    sole_width: float = param(0.075, unit="m", gt=0.0, doc="sole box width (y)")
    behind: float = param(0.10, unit="m", ge=0.0, doc="zone extent behind the feet midpoint")
    ahead: float = param(0.15, unit="m", ge=0.0, doc="zone extent ahead of the feet midpoint")
    side: float = param(0.12, unit="m", ge=0.0, doc="zone half-width beside the midpoint")
    overwrite_known: bool = param(False, doc="also overwrite known cells in the zone")


@dataclass
class MappingConfig:
    """Elevation map geometry, fusion and clean-up parameters."""

    resolution: float = param(0.01, unit="m", gt=0.0, le=1.0, doc="cell edge length")
    length_x: float = param(4.0, unit="m", gt=0.0, le=100.0, doc="map extent along x")
    length_y: float = param(4.0, unit="m", gt=0.0, le=100.0, doc="map extent along y")
    position_x: float = param(0.0, unit="m", doc="initial map centre x (world)")
    position_y: float = param(0.0, unit="m", doc="initial map centre y (world)")
    motion: str = param("robot-centric", choices=MOTION_MODES,
                        doc="robot-centric: the map follows the robot; world-fixed: never moves")
    min_variance: float = param(9.0e-6, unit="m^2", gt=0.0, doc="lower clamp of cell variance")
    max_variance: float = param(9.0e-4, unit="m^2", gt=0.0,
                                doc="cells above this variance become unknown")
    mahalanobis_distance_threshold: float = param(2.5, unit="-", gt=0.0,
                                                  doc="fuse only measurements closer than this")
    multi_height_noise: float = param(9.0e-6, unit="m^2", ge=0.0,
                                      doc="variance added to an old cell on a far measurement")
    min_horizontal_variance: float | None = param(
        None, unit="m^2", doc="lower clamp of horizontal variance; None = (resolution/2)^2")
    max_horizontal_variance: float = param(0.5, unit="m^2", gt=0.0,
                                           doc="upper clamp of horizontal variance")
    # elevation_mapping compiles in 1.0 s (a sweeping laser) and its README
    # advises about the frame period for a camera. A depth frame is one scan
    # (all its points share one stamp), so the default is just under one 30 Hz
    # frame period: with 1.0 s the noisy higher points of 30 frames would keep
    # replacing the estimate and bias it upwards.
    scanning_duration: float = param(0.02, unit="s", ge=0.0,
                                     doc="measurements within this time belong to one scan")
    increase_height_alpha: float = param(0.0, unit="-", ge=0.0, le=0.99,
                                         doc="blend of old height when a higher point replaces")
    new_obstacle_jump: float = param(
        0.0, unit="m", ge=0.0,
        doc="a point this much higher than an old cell (not fused in this scan) resets it as "
            "an unknown cell would be, and the cell's shadow (the cells the point hides, "
            "out to new_obstacle_shadow) takes its height until seen: an object moved in "
            "where floor was known (elevation_mapping grows the old cell's variance by "
            "multi_height_noise per point instead: a 25 cm box moved onto known floor read "
            "3 cm after 30 frames, the floor behind its face stayed). 0: off "
            "(elevation_mapping)")
    new_obstacle_shadow: float = param(0.3, unit="m", ge=0.0,
                                       doc="longest shadow behind a new obstacle's point "
                                           "that takes its height")
    new_obstacle_hidden_height: float = param(
        0.0, unit="m", ge=0.0,
        doc="the shadow of a new obstacle is at least this much higher than the floor it "
            "hides, until seen: the face is seen only up to the view's upper edge (NAO's "
            "Xtion sees a 25 cm box's face to 13 cm from 0.7 m and its top from nowhere: "
            "0.5 m of least range), so the object may be taller than the point that found "
            "it. 0: the point's height")
    enable_visibility_cleanup: bool = param(True, doc="clear cells that rays pass through")
    visibility_cleanup_rate: float = param(1.0, unit="Hz", gt=0.0,
                                           doc="rate of the visibility clean-up")
    fused_map_rate: float = param(1.0, unit="Hz", gt=0.0, doc="rate of the deterministic fusion")
    time_tolerance: float = param(0.0, unit="s", ge=0.0,
                                  doc="a frame older than the newest by more is stale (dropped)")
    sensor: SensorConfig = field(default_factory=SensorConfig)
    safe_zone: SafeZoneConfig = field(default_factory=SafeZoneConfig)

    @property
    def min_horizontal_variance_value(self) -> float:
        """The effective lower clamp of horizontal variance [m^2]."""
        if self.min_horizontal_variance is None:
            return (self.resolution / 2.0) ** 2
        return self.min_horizontal_variance

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (ny, nx) [cells]."""
        nx = max(1, round(self.length_x / self.resolution))
        ny = max(1, round(self.length_y / self.resolution))
        return ny, nx

    def validate(self) -> None:
        """Raise ConfigError on inconsistent values."""
        if self.max_variance <= self.min_variance:
            raise ConfigError(f"must exceed min_variance ({self.min_variance}), "
                              f"got {self.max_variance}", field="max_variance")
        hmin = self.min_horizontal_variance_value
        if not hmin > 0.0 or hmin >= self.max_horizontal_variance:
            raise ConfigError(f"must be in (0, max_horizontal_variance), got {hmin}",
                              field="min_horizontal_variance")
        ny, nx = self.shape
        if ny * nx > 25_000_000:
            raise ConfigError(f"{ny} x {nx} cells is too large", field="length_x")
        self.sensor.validate()
