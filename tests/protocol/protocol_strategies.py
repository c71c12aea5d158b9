"""Hypothesis strategies for every protocol message (valid messages only)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import protocol as p
from protocol import messages as m


def floats(lo: float = -1e6, hi: float = 1e6) -> st.SearchStrategy[float]:
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False)


def text(max_size: int = 20) -> st.SearchStrategy[str]:
    return st.text(max_size=max_size)


def key_word(max_size: int = 20) -> st.SearchStrategy[str]:
    return st.text(alphabet="abcXYZ019_.-", min_size=1, max_size=max_size)


def vec(n: int, lo: float = -100.0, hi: float = 100.0) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.float64, (n,), elements=floats(lo, hi))


@st.composite
def quaternion(draw: st.DrawFn) -> np.ndarray:
    q = draw(hnp.arrays(np.float64, (4,), elements=floats(-1.0, 1.0)))
    norm = float(np.linalg.norm(q))
    if norm < 0.1:
        return np.array([0.0, 0.0, 0.0, 1.0])
    return q / norm


def foot_pose() -> st.SearchStrategy[p.FootPose]:
    return st.builds(p.FootPose, x=floats(), y=floats(), z=floats(-10, 10), yaw=floats(-4, 4))


@st.composite
def footstep(draw: st.DrawFn) -> p.Footstep:
    k = draw(st.integers(0, 12))
    return p.Footstep(side=draw(st.sampled_from(p.Side)), x=draw(floats()), y=draw(floats()),
                      z=draw(floats(-10, 10)), yaw=draw(floats(-4, 4)),
                      swing_height=draw(floats(0.0, 1.0)),
                      swing=draw(hnp.arrays(np.float64, (k, 3), elements=floats())))


@st.composite
def footstep_plan(draw: st.DrawFn) -> p.FootstepPlan:
    t_ss = draw(floats(0.01, 5.0))
    t_ds = draw(floats(0.0, 5.0))
    return p.FootstepPlan(
        plan_id=draw(text().filter(bool)), goal_id=draw(text()),
        start=p.Stance(left=draw(foot_pose()), right=draw(foot_pose())),
        footsteps=draw(st.lists(footstep(), max_size=6)),
        t_s=t_ss + t_ds, t_ss=t_ss, t_ds=t_ds,
        foot_length=draw(floats(0.01, 1.0)), foot_width=draw(floats(0.01, 1.0)))


@st.composite
def depth_frame(draw: st.DrawFn) -> p.DepthFrame:
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    return p.DepthFrame(width=w, height=h, fx=draw(floats(0.1, 2000)),
                        fy=draw(floats(0.1, 2000)), cx=draw(floats(-100, 1000)),
                        cy=draw(floats(-100, 1000)),
                        depth=draw(hnp.arrays(np.uint16, (h, w))),
                        camera_position=draw(vec(3)), camera_orientation=draw(quaternion()),
                        capture_stamp_ns=draw(st.integers(0, 2**63 - 1)))


def joint_names(n: int) -> st.SearchStrategy[list[str]]:
    return st.lists(st.text(min_size=1, max_size=30), min_size=n, max_size=n, unique=True)


@st.composite
def robot_state(draw: st.DrawFn) -> p.RobotState:
    n = draw(st.integers(0, 30))
    return p.RobotState(
        tick=draw(st.integers(0, 2**64 - 1)), joint_names=draw(joint_names(n)),
        joint_positions=draw(vec(n, -10, 10)), joint_velocities=draw(vec(n)),
        base_position=draw(vec(3)), base_orientation=draw(quaternion()),
        imu_orientation=draw(quaternion()), imu_angular_velocity=draw(vec(3)),
        imu_linear_acceleration=draw(vec(3)), left_fsr=draw(vec(4, 0, 100)),
        right_fsr=draw(vec(4, 0, 100)), left_contact=draw(st.booleans()),
        right_contact=draw(st.booleans()), fallen=draw(st.booleans()))


@st.composite
def base_pose(draw: st.DrawFn) -> m.BasePose:
    a = draw(hnp.arrays(np.float64, (6, 6), elements=floats(-1.0, 1.0)))
    covariance = 0.5 * (a + a.T)  # exactly symmetric
    np.fill_diagonal(covariance, np.abs(np.diag(covariance)))
    return m.BasePose(tick=draw(st.integers(0, 2**64 - 1)), position=draw(vec(3)),
                      orientation=draw(quaternion()), linear_velocity=draw(vec(3)),
                      covariance=covariance, left_contact=draw(st.booleans()),
                      right_contact=draw(st.booleans()))


@st.composite
def joint_command(draw: st.DrawFn) -> p.JointCommand:
    n = draw(st.integers(0, 30))
    return p.JointCommand(tick=draw(st.integers(0, 2**64 - 1)), joint_names=draw(joint_names(n)),
                          positions=draw(vec(n, -10, 10)),
                          velocities=draw(st.none() | vec(n)))


def map_layer(shape: tuple[int, int]) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.float32, shape,
                      elements=st.floats(-10, 10, width=32) | st.just(np.float32(np.nan)))


@st.composite
def elevation_map(draw: st.DrawFn) -> p.ElevationMap:
    shape = (draw(st.integers(1, 10)), draw(st.integers(1, 10)))
    variance = draw(st.none() | hnp.arrays(np.float32, shape,
                                            elements=st.floats(0, 1, width=32)))
    return p.ElevationMap(elevation=draw(map_layer(shape)), resolution=draw(floats(1e-3, 1.0)),
                          origin=draw(vec(2)), variance=variance,
                          min=draw(st.none() | map_layer(shape)),
                          max=draw(st.none() | map_layer(shape)), frame=draw(text()))


@st.composite
def planner_tree(draw: st.DrawFn) -> p.PlannerTree:
    n = draw(st.integers(0, 15))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    path = draw(st.lists(st.integers(0, n - 1), max_size=n)) if n else []
    return p.PlannerTree(
        plan_id=draw(text()), goal_id=draw(text()),
        midpoints=draw(hnp.arrays(np.float64, (n, 4), elements=floats())),
        left_feet=draw(hnp.arrays(np.float64, (n, 4), elements=floats())),
        right_feet=draw(hnp.arrays(np.float64, (n, 4), elements=floats())),
        parents=np.array(parents[:n], dtype=np.int32), path=np.array(path, dtype=np.int32))


MESSAGES: dict[type[m.Message], st.SearchStrategy[m.Message]] = {
    p.Goal: st.builds(p.Goal, goal_id=text(), x=floats(), y=floats(),
                      yaw=st.none() | floats(-4, 4), radius=floats(1e-3, 100.0)),
    p.GoalReply: st.builds(p.GoalReply, goal_id=text(), accepted=st.booleans(),
                           reason=text(200), plan_id=text(),
                           steps=st.integers(0, m.MAX_FOOTSTEPS),
                           tree_size=st.integers(0, 10**6), iterations=st.integers(0, 10**6),
                           planning_time_ms=floats(0.0, 1e6)),
    p.FootstepPlan: footstep_plan(),
    p.PlanAck: st.builds(p.PlanAck, plan_id=text(), accepted=st.booleans(), reason=text(200)),
    p.ExecutionStatus: st.builds(p.ExecutionStatus, plan_id=text(),
                                 state=st.sampled_from(p.ExecutionState),
                                 step_index=st.integers(-1, m.MAX_FOOTSTEPS),
                                 steps_total=st.integers(0, m.MAX_FOOTSTEPS), detail=text(200)),
    p.GaitState: st.builds(p.GaitState, tick=st.integers(0, 2**64 - 1), plan_id=text(),
                           step_index=st.integers(-1, m.MAX_FOOTSTEPS),
                           support=st.sampled_from(p.Support), phase=floats(0.0, 1.0),
                           com=vec(3), com_velocity=vec(3), zmp=vec(3), left_foot=vec(4),
                           right_foot=vec(4)),
    p.DepthFrame: depth_frame(),
    p.RobotState: robot_state(),
    m.BasePose: base_pose(),
    p.JointCommand: joint_command(),
    p.ElevationMap: elevation_map(),
    p.PlannerTree: planner_tree(),
    p.Cancel: st.builds(p.Cancel, plan_id=text(), reason=text(200)),
    p.Heartbeat: st.builds(p.Heartbeat, sender=key_word(), state=text(),
                           uptime_s=floats(0.0, 1e9),
                           counters=st.dictionaries(st.text(min_size=1, max_size=20),
                                                    st.integers(0, 2**64 - 1), max_size=8)),
    p.MoveBox: st.builds(p.MoveBox, patch=st.integers(0, 10_000), x=floats(-1e3, 1e3),
                         y=floats(-1e3, 1e3), yaw=st.none() | floats(-10.0, 10.0),
                         speed_mps=floats(1e-3, 2.0)),
}

any_message = st.one_of(*MESSAGES.values())
