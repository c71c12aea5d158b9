"""Gait generator: footstep timeline + IS-MPC + swing feet, one control period per call.

Pure: numpy in, numpy out. The gait daemon (and the closed loop) call
:meth:`GaitGenerator.tick` every control period and hand the reference to the
kinematic controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from runtime.gait.mpc import VariableHeightMpc
from runtime.gait.params import GaitParams
from runtime.gait.plan import FootstepPlan, rest_com
from runtime.gait.schedule import GaitSchedule


@dataclass(frozen=True)
class GaitReference:
    """What the whole body should do at plan time ``t``."""

    t: float  # [s] plan time
    com: np.ndarray  # (3,) [m]
    com_velocity: np.ndarray  # (3,) [m/s]
    zmp: np.ndarray  # (3,) [m]
    left_foot: np.ndarray  # (4,) x, y, z [m], yaw [rad] of the sole centre
    right_foot: np.ndarray  # (4,)
    left_velocity: np.ndarray  # (4,) [m/s, rad/s]
    right_velocity: np.ndarray  # (4,)
    support: int  # 0 double, 1 left, 2 right
    finished: bool  # plan executed and the CoM settled over the final stance


class GaitGenerator:
    """Runs a plan through the MPC tick by tick.

    Args:
        plan: Start stance and footsteps.
        params: Gait parameters.
        initial_com: CoM [m] at plan time 0 (at rest); default: the start stance
            midpoint raised by g / omega^2.
    """

    def __init__(self, plan: FootstepPlan, params: GaitParams,
                 initial_com: np.ndarray | None = None) -> None:
        params.validate()
        self.params = params
        self.schedule = GaitSchedule(plan, params.timing, params.reach,
                                     0.5 * np.asarray(params.mpc.shrunk_box()))
        self.dt = params.timing.control_period
        mpc = params.mpc
        if initial_com is None:
            initial_com = rest_com(plan.start_left, plan.start_right, mpc.com_height)
        com = np.asarray(initial_com, dtype=np.float64)
        initial = np.column_stack([com, np.zeros(3), com - np.array([0.0, 0.0,
                                                                    mpc.com_height])])
        self.mpc = VariableHeightMpc(mpc, self.dt, initial, frame_yaw=self.schedule.frame_yaw)
        self.tick_index = 0

    @property
    def time(self) -> float:
        """Plan time [s] of the current state."""
        return self.tick_index * self.dt

    def reference(self) -> GaitReference:
        """The reference at the current time (no MPC step)."""
        t = self.time
        left, left_v = self.schedule.foot("left", t)
        right, right_v = self.schedule.foot("right", t)
        state = self.mpc.state
        settled = (t >= self.schedule.duration
                   and float(np.linalg.norm(state.com_velocity)) < 1e-3)
        return GaitReference(t=t, com=state.com, com_velocity=state.com_velocity,
                             zmp=state.zmp, left_foot=left, right_foot=right,
                             left_velocity=left_v, right_velocity=right_v,
                             support=self.schedule.support(t), finished=settled)

    def tick(self) -> GaitReference:
        """One control period: MPC step from t_k, then the reference at t_{k+1}."""
        t = self.time
        centres = self.schedule.zmp_centres(t + self.mpc.box_offsets)
        targets = None
        if self.params.mpc.zmp_height_target == "stance-mean":
            targets = centres[1:].copy()
            times = t + self.mpc.offsets
            targets[:, 2] = np.minimum(
                self.schedule.stance_mean_heights(times),
                self.schedule.com_height_caps(times) - self.params.mpc.com_height)
        fixed_box = None
        start_box = self.schedule.start_box
        first_end = self.schedule.first_double_support_end
        if start_box is not None and t < first_end:
            # the instants still inside the first double support: the box between the feet
            rows = t + self.mpc.box_offsets < first_end - 1e-9
            fixed_box = (rows, start_box[0], start_box[1])
        self.mpc.step(t, centres, targets, fixed_box)
        self.tick_index += 1
        return self.reference()


@dataclass(frozen=True)
class Trajectory:
    """A sampled gait (DESIGN 4.3 TRAJ.npz fields)."""

    t: np.ndarray  # [T] [s]
    com: np.ndarray  # [T, 3] [m]
    zmp: np.ndarray  # [T, 3] [m]
    left_foot: np.ndarray  # [T, 4]
    right_foot: np.ndarray  # [T, 4]
    support: np.ndarray  # [T] 0 double, 1 left, 2 right
    failures: int  # QPs that failed

    def arrays(self) -> dict[str, np.ndarray]:
        """The DESIGN 4.3 arrays by name."""
        return {"t": self.t, "com": self.com, "zmp": self.zmp, "left_foot": self.left_foot,
                "right_foot": self.right_foot, "support": self.support}


def run_offline(plan: FootstepPlan, params: GaitParams, settle: float = 1.0) -> Trajectory:
    """Run the MPC alone over the whole plan plus ``settle`` seconds [s]."""
    generator = GaitGenerator(plan, params)
    ticks = round((generator.schedule.duration + settle) / generator.dt)
    refs = [generator.reference()]
    for _ in range(ticks):
        refs.append(generator.tick())
    return Trajectory(
        t=np.array([r.t for r in refs]),
        com=np.array([r.com for r in refs]),
        zmp=np.array([r.zmp for r in refs]),
        left_foot=np.array([r.left_foot for r in refs]),
        right_foot=np.array([r.right_foot for r in refs]),
        support=np.array([r.support for r in refs], dtype=np.int8),
        failures=generator.mpc.stats.failures)
