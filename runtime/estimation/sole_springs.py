"""A loaded sole on four springs: how far it sinks into the ground and rocks under its FSRs.

NAO's sole rests on its four FSRs; the foot's compliance (the sole plate,
the geared ankle) is modelled as four vertical springs, one under each FSR,
so the loads say the sole's offset and tilt against the ground under it.
Pure: numpy in, numpy out.
"""

from __future__ import annotations

import numpy as np

from runtime.estimation.estimator_params import EstimatorParams
from runtime.estimation.lie import exp_so3


def sole_compression(fsr: np.ndarray, params: EstimatorParams) -> tuple[np.ndarray, np.ndarray]:
    """The loaded sole in the frame of the ground under it: (offset [m], rotation).

    Four springs of a quarter of the stiffness, one under each FSR (FL, FR, RL,
    RR at (+-a, +-b)), sink by their loads: the sole's centre by the mean, its
    pitch and roll by the front-rear and left-right differences.
    """
    p = params
    k = p.sole_stiffness_n_per_m
    if k <= 0.0:
        return np.zeros(3), np.eye(3)
    sink = np.clip(fsr, 0.0, None) / (k / 4.0)  # [m] each spring
    centre = float(np.mean(sink))
    slope_x = (sink[0] + sink[1] - sink[2] - sink[3]) / (4.0 * p.spring_half_length_m)
    slope_y = (sink[0] + sink[2] - sink[1] - sink[3]) / (4.0 * p.spring_half_width_m)
    # front lower: nose down (+ about y); left lower: - about x
    return np.array([0.0, 0.0, -centre]), exp_so3(np.array([-slope_y, slope_x, 0.0]))
