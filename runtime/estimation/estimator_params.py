"""The base estimator's noise model, contact rules and limits (``[estimator]`` of gait.toml).

Read by :class:`runtime.estimation.invariant_ekf.BaseEstimator`; every figure
carries its unit and where it was measured.
"""

from __future__ import annotations

from dataclasses import dataclass

from runtime.config import param


@dataclass(frozen=True)
class EstimatorParams:
    """Noise model and contact rules of the base estimator (``[estimator]`` of gait.toml)."""

    gyro_noise_density_dps: float = param(
        0.03, unit="deg/s/sqrt(Hz)", gt=0.0,
        doc="gyro white noise (B-Human's NAO figure; robot_sim.sensors models the same)")
    gyro_bias_sigma_dps: float = param(
        0.2, unit="deg/s", gt=0.0,
        doc="prior sigma of each gyro bias axis (a still NAO above 1 deg/s is recalibrated)")
    gyro_bias_walk_dps: float = param(
        0.002, unit="deg/s/sqrt(s)", ge=0.0, doc="random walk of the gyro bias")
    accel_noise_density: float = param(
        0.025, unit="m/s^2/sqrt(Hz)", gt=0.0,
        doc="accelerometer noise: 2.5x the sensor's 1 % of g per 100 Hz sample, for the "
            "vibration of foot impacts (at 1x the tilt is overconfident, its NEES 2.4x what "
            "it should be; measured with bench/estimation.py)")
    encoder_bits: int = param(12, ge=0, le=24,
                              doc="joint encoder resolution, bits per turn (NAO: 12); 0 = exact")
    kinematics_position_floor_m: float = param(
        0.0015, unit="m", gt=0.0,
        doc="sole position error beyond the encoders': the ~1 mm compliant sole and link "
            "tolerances")
    kinematics_rotation_floor_deg: float = param(
        0.15, unit="deg", gt=0.0,
        doc="sole roll and pitch error beyond the encoders' (the sole's rocking, modelled "
            "from its FSR loads, is ~0.1 deg off)")
    kinematics_yaw_floor_deg: float = param(
        0.05, unit="deg", gt=0.0,
        doc="sole yaw error beyond the encoders' (nothing rocks about the vertical; small, "
            "so that a slipping foot is told from a turning torso)")
    foot_slip_density: float = param(
        0.0005, unit="m/sqrt(s)", ge=0.0,
        doc="random walk of a foot in contact (small slips)")
    foot_tilt_density_dps: float = param(
        0.5, unit="deg/sqrt(s)", ge=0.0,
        doc="random walk of a standing foot's roll and pitch beyond the modelled rocking")
    foot_yaw_density_dps: float = param(
        0.02, unit="deg/sqrt(s)", ge=0.0,
        doc="random walk of a standing foot's yaw: the heading is carried from foot to foot")
    bounce_slip_density: float = param(
        0.005, unit="m/sqrt(s)", ge=0.0,
        doc="random walk of a standing foot while it is unloaded for a moment (a bounce): "
            "nothing holds it then")
    bounce_yaw_density_dps: float = param(
        3.0, unit="deg/sqrt(s)", ge=0.0,
        doc="random walk of its yaw then (measured: both feet spun 0.8 deg in 0.7 s of "
            "load flipping between them, the gyro saw it)")
    contact_force_n: float = param(
        10.0, unit="N", ge=0.0,
        doc="a foot carrying this much (its four FSRs summed) stands (NAO weighs ~52 N)")
    lift_time_s: float = param(
        0.05, unit="s", ge=0.0,
        doc="a foot unloaded this long has lifted (its landmark is dropped); a shorter gap "
            "is a bounce on the spot (the load can flip between the feet from one 10 ms "
            "sample to the next during a weight shift) and keeps it")
    sole_stiffness_n_per_m: float = param(
        5.2e4, unit="N/m", ge=0.0,
        doc="vertical stiffness between the sole and the ground, split over four springs "
            "each under one FSR: the sole sinks and rocks with the FSR loads (NAO: ~1 mm "
            "under its weight, the geared joints and the sole plate on its FSRs; "
            "robot_sim's default); 0 = rigid")
    spring_half_length_m: float = param(
        0.075, unit="m", gt=0.0,
        doc="the springs' x offset from the sole centre (robot_sim: the sole box's corners, "
            "each FSR reading one corner; a real NAO: its FSRs, ~0.05 m)")
    spring_half_width_m: float = param(
        0.0375, unit="m", gt=0.0, doc="the springs' y offset from the sole centre")
    tilt_sigma_deg: float = param(
        0.5, unit="deg", ge=0.0,
        doc="sigma given to the inertial unit's roll and pitch (its 0.2 deg error is "
            "correlated over ~1 s, so it is weighted as one sample per tilt_period_s); "
            "0 = not used")
    tilt_period_s: float = param(0.5, unit="s", gt=0.0,
                                 doc="the inertial unit's roll and pitch used once per this")
    gate_chi2: float = param(
        25.0, gt=0.0,
        doc="a foot measurement whose position or orientation part has a squared "
            "Mahalanobis distance beyond this (3 dof each; chi2 p = 1e-5 is 25.9) is "
            "refused (the foot slipped or rocked)")
    reanchor_after: int = param(
        2, ge=1, doc="refused measurements in a row after which the foot is re-anchored "
                     "where the kinematics put it (a standing foot slipped: measured, a "
                     "loaded foot turned 0.27 deg in 30 ms; the gyro saw it)")
    max_update_dt_s: float = param(
        0.2, unit="s", gt=0.0,
        doc="an update spanning longer than this (the gait loop stalled, its states "
            "skipped) is not integrated: one IMU sample held over seconds throws the "
            "pose metres off. The filter is re-seated on the foot that stood through "
            "the gap instead (counted, with its reason; runtime.estimation.invariant_ekf)")
    gap_velocity_sigma: float = param(
        0.1, unit="m/s", gt=0.0,
        doc="the velocity's sigma after such a gap (it starts at 0: the robot's driver "
            "holds a safe posture while its controller is silent)")
    initial_position_sigma_m: float = param(
        0.002, unit="m", gt=0.0,
        doc="the start stance against the world it defines (the robot settles after it is "
            "put down)")
    initial_yaw_sigma_deg: float = param(0.2, unit="deg", gt=0.0)
    initial_tilt_sigma_deg: float = param(0.5, unit="deg", gt=0.0)
    initial_velocity_sigma: float = param(0.01, unit="m/s", gt=0.0,
                                          doc="the robot starts standing")
