"""On-board state estimation benchmark: drift of the base pose over a walk with stairs.

    python bench/estimation.py [--quick] [--seeds 0,1] [--distance 3.0]

The simulated NAO (robot_sim.nao, its own sensors: 12-bit encoders, a biased
gyro whose integrated yaw drifts, noisy FSRs) walks a lane staircase course in
closed loop (runtime's walking controller): flat ground, three 3 cm steps up,
a landing, two steps down, flat again, with 10 cm alternating steps. Every
RobotState goes to the on-board estimator (runtime.estimation: contact-aided
invariant EKF) and, for comparison, to the simulator-side leg odometry
(robot_sim.estimator.LegOdometry). Ground truth is read here only to score.

Prints a table per run, then as its LAST line one JSON object: drift_percent
(final torso position error over the distance walked, worst seed),
yaw_drift_deg (final torso heading error, worst seed), imu_yaw_drift_deg (the
inertial unit's own heading error at the end, for scale),
legodometry_drift_percent and legodometry_yaw_drift_deg (the driver-side
estimate on the same runs), nees_mean (6-dof pose NEES averaged over the
walk; 6 if consistent), nees_above_99_fraction (samples above the chi-square
99 % bound; 0.01 if consistent), update_median_us, update_p99_us (wall time of
one estimator update) and update_cpu_p99_us (its CPU time: what is left of the
p99 without the other processes of a shared machine).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from protocol.scenario import Scenario, parse_scenario
from robot_sim import model
from robot_sim.estimator import LegOdometry
from robot_sim.nao import NaoSim, SimParams
from robot_sim.sensors import SensorParams
from runtime.angles import quaternion_matrix, yaw_of
from runtime.estimation import BaseEstimator, EstimatorParams, LegKinematics
from runtime.estimation.lie import log_so3
from runtime.gait.controller import WalkingController, simulated_nao_params
from runtime.gait.plan import FootstepPlan, plan_from_steps
from runtime.kinematics.ik import WholeBodyIk

STEP = 0.10  # [m] forward per step; each swing covers twice that
HALF_WIDTH = 0.055  # [m] sole centre beside the midpoint
LANE = 0.25  # [m] lane width (left lane y in [0, LANE], right lane mirrored)
RISER = 0.03  # [m]
APEX = 0.03  # [m] swing apex of hand-written steps (SwingParams.default_apex)
CHI2_6_99 = 16.812  # chi-square 99 % quantile, 6 dof
CHI2_6_001 = 0.872  # chi-square 1 % quantile, 6 dof


def lane_course(distance: float = 3.0) -> Scenario:
    """A straight course of ``distance`` [m] with lane stairs up and down in its middle.

    Each foot has its own lane (as the thesis' staircases, Fig. 5.3): a left-lane
    riser stands midway between two left landings, the right lane's 10 cm
    further on, so every foot is always wholly on one level. Up three risers
    from a third of the way, down two from two thirds (the last level stays
    one riser up to the end).
    """
    first_up = 0.2 * round(0.25 * distance / 0.2)  # [m] a left-lane riser (multiple of 0.2)
    first_down = first_up + 1.2
    patches = []
    for y, offset in ((LANE / 2, 0.0), (-LANE / 2, STEP)):
        end = distance + 0.6
        for k in range(3):  # level k + 1: from the k-th riser up to the (2 - k)-th down
            start = first_up + offset + 0.4 * k
            stop = end if k == 0 else first_down + offset + 0.4 * (2 - k)
            patches.append({"center": [0.5 * (start + stop), y],
                            "size": [stop - start, LANE], "height": round(RISER * (k + 1), 4)})
    return parse_scenario({
        "name": f"estimation-lanes-{distance:.1f}m",
        "robot": {"start": [0.0, 0.0, 0.0]},
        "goal": {"position": [distance, 0.0]},
        "map": {"source": "ground-truth"}, "patch": patches})


def course_plan(scenario: Scenario, distance: float, left: np.ndarray, right: np.ndarray
                ) -> FootstepPlan:
    """Alternating 10 cm steps to ``distance`` [m], heights from the course, feet closed."""
    steps = []
    count = round(distance / STEP)
    for k in range(1, count + 1):
        side = "left" if k % 2 == 1 else "right"
        start = left if side == "left" else right
        x = float(start[0]) + STEP * k  # [m] each foot lands one step ahead of the other
        y = float(start[1])
        z = float(scenario.ground_height(x, y))
        steps.append((side, (x, y, z, float(start[3]))))
    last_side, last = steps[-1][0], steps[-1][1]
    closing = "right" if last_side == "left" else "left"
    start = right if closing == "right" else left
    y = float(start[1])
    steps.append((closing, (last[0], y, float(scenario.ground_height(last[0], y)), last[3])))
    return plan_from_steps(left, right, steps, apex=APEX)


@dataclass
class WalkLog:
    """A walk's estimates and truth, one row per RobotState."""

    t: np.ndarray  # [s]
    ekf_position: np.ndarray  # [T, 3] torso, world
    ekf_rotation: np.ndarray  # [T, 3, 3]
    ekf_covariance: np.ndarray  # [T, 6, 6]
    odometry_position: np.ndarray  # [T, 3] robot_sim.estimator.LegOdometry's torso
    odometry_rotation: np.ndarray  # [T, 3, 3]
    imu_yaw: np.ndarray  # [T] [rad] the inertial unit's own heading
    true_position: np.ndarray  # [T, 3] ground truth torso
    true_rotation: np.ndarray  # [T, 3, 3]
    update_s: np.ndarray  # [T] wall time of each estimator update
    update_cpu_s: np.ndarray  # [T] CPU time of the same (this thread's: no preemption)
    fell: bool
    finished: bool
    touchdowns: int
    refused: int

    def distance(self) -> float:
        """Horizontal distance [m] from the torso's start to its end (ground truth).

        Not the path length: the torso sways 2-3 cm to each side every step, which
        would nearly double the distance of a straight walk.
        """
        return float(np.linalg.norm(self.true_position[-1, :2] - self.true_position[0, :2]))

    def position_error(self, estimated: np.ndarray) -> np.ndarray:
        """[T] torso position error [m]."""
        return np.asarray(np.linalg.norm(estimated - self.true_position, axis=1))

    def yaw_error_deg(self, rotations: np.ndarray) -> np.ndarray:
        """[T] torso heading error [deg]."""
        return np.array([abs(math.degrees(math.remainder(yaw_of(a) - yaw_of(b), 2 * math.pi)))
                         for a, b in zip(rotations, self.true_rotation, strict=True)])

    def pose_errors(self) -> np.ndarray:
        """[T, 6] truth minus estimate: position [m], world-frame rotation vector [rad]."""
        rot = np.array([log_so3(t @ e.T) for t, e in zip(self.true_rotation, self.ekf_rotation,
                                                          strict=True)])
        return np.hstack([self.true_position - self.ekf_position, rot])

    def nees(self) -> np.ndarray:
        """[T] normalised estimation error squared of the 6-dof pose."""
        errors = self.pose_errors()
        return np.einsum("ti,tij,tj->t", errors, np.linalg.inv(self.ekf_covariance), errors)


def walk(scenario: Scenario, distance: float, seed: int = 0, start_delay: float = 0.5,
         params: EstimatorParams | None = None,
         gyro_bias_z_dps: float | None = None) -> WalkLog:
    """Walk the course in closed loop; estimate the base pose from each RobotState.

    ``gyro_bias_z_dps`` [deg/s] replaces the gyro's drawn z bias (the inertial
    unit's yaw then drifts by that much per second).
    """
    controller_params = simulated_nao_params()
    sim_params = SimParams(sensors=SensorParams(seed=seed))
    mid = np.array(scenario.start_midpoint())
    with NaoSim(scenario, sim_params) as sim:
        if gyro_bias_z_dps is not None:
            sim.sensors.gyro_bias[2] = math.radians(gyro_bias_z_dps)
        dt = sim.params.control_period
        state = sim.read_state()
        ik = WholeBodyIk(controller_params.kinematics, state.q, mid, dt)
        left, right = ik.sole_pose("left"), ik.sole_pose("right")
        estimator = BaseEstimator(LegKinematics(ik.model, ik.joint_q_index), params)
        estimator.start(state.q, state.imu_quaternion, left, right, state.fsr_left,
                        state.fsr_right)
        odometry = LegOdometry.at_start(scenario, state.q)
        odometry.update(state.q, state.imu_quaternion, state.foot_force)
        plan = course_plan(scenario, distance, left, right)
        rows: dict[str, list[np.ndarray]] = {k: [] for k in (
            "t", "ep", "er", "ec", "op", "or", "iy", "tp", "tr", "us", "cpu")}
        hold = sim.joint_targets
        controller: WalkingController | None = None
        limit = start_delay + 60.0 + 0.6 * len(plan.footsteps)
        while sim.t < limit:
            if controller is None and sim.t >= start_delay - 1e-9:
                controller = WalkingController(plan, controller_params, state.q, mid)
            if controller is not None:
                targets = controller.tick(state.q, state.imu_quaternion, state.fsr_left,
                                          state.fsr_right, state.gyro).joint_targets
            else:
                targets = hold
            state = sim.step_control(targets)
            started, cpu_started = time.perf_counter(), time.thread_time()
            estimate = estimator.update(state.q, state.imu_quaternion, state.gyro,
                                        state.accelerometer, state.fsr_left, state.fsr_right,
                                        dt)
            rows["us"].append(np.array(time.perf_counter() - started))
            rows["cpu"].append(np.array(time.thread_time() - cpu_started))
            odometry.update(state.q, state.imu_quaternion, state.foot_force)
            truth = sim._link_pose(model.TORSO_LINK)  # ground truth: scoring only
            rows["t"].append(np.array(sim.t))
            rows["ep"].append(estimate.position)
            rows["er"].append(estimate.rotation)
            rows["ec"].append(estimate.covariance)
            rows["op"].append(odometry.torso.position)
            rows["or"].append(odometry.torso.rotation)
            rows["iy"].append(np.array(yaw_of(quaternion_matrix(state.imu_quaternion))))
            rows["tp"].append(truth.position)
            rows["tr"].append(truth.rotation)
            if state.fallen or (controller is not None and controller.finished):
                break
        a = {k: np.array(v) for k, v in rows.items()}
        return WalkLog(t=a["t"], ekf_position=a["ep"], ekf_rotation=a["er"],
                       ekf_covariance=a["ec"], odometry_position=a["op"],
                       odometry_rotation=a["or"], imu_yaw=a["iy"], true_position=a["tp"],
                       true_rotation=a["tr"], update_s=a["us"],
                       update_cpu_s=a["cpu"], fell=bool(state.fallen),
                       finished=controller is not None and controller.finished,
                       touchdowns=estimator.stats.touchdowns, refused=estimator.stats.refused)


def figures(log: WalkLog) -> dict[str, float]:
    """The scores of one walk."""
    distance = log.distance()
    nees = log.nees()
    true_yaw = np.array([yaw_of(r) for r in log.true_rotation])
    return {
        "distance_m": distance,
        "drift_percent": 100.0 * float(log.position_error(log.ekf_position)[-1]) / distance,
        "yaw_drift_deg": float(log.yaw_error_deg(log.ekf_rotation)[-1]),
        "legodometry_drift_percent": 100.0 * float(
            log.position_error(log.odometry_position)[-1]) / distance,
        "legodometry_yaw_drift_deg": float(log.yaw_error_deg(log.odometry_rotation)[-1]),
        "imu_yaw_drift_deg": abs(math.degrees(math.remainder(
            float(log.imu_yaw[-1] - true_yaw[-1]), 2 * math.pi))),
        "nees_mean": float(np.mean(nees)),
        "nees_above_99_fraction": float(np.mean(nees > CHI2_6_99)),
        "nees_below_1_fraction": float(np.mean(nees < CHI2_6_001)),
        "update_median_us": float(np.median(log.update_s) * 1e6),
        "update_p99_us": float(np.percentile(log.update_s, 99) * 1e6),
        "update_cpu_p99_us": float(np.percentile(log.update_cpu_s, 99) * 1e6),
    }


def main(argv: list[str] | None = None) -> int:
    """Walk the course once per seed and print the table and the JSON figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed, 1.5 m")
    parser.add_argument("--seeds", default="0,1,2", help="sensor seeds (comma-separated)")
    parser.add_argument("--distance", type=float, default=3.0, help="[m] course length")
    parser.add_argument("--gyro-bias-z", type=float, default=0.5, metavar="DEG_S",
                        help="gyro z bias [deg/s] (default 0.5: 2.5 sigma of the sensor model)")
    args = parser.parse_args(argv)
    seeds = [0] if args.quick else [int(s) for s in args.seeds.split(",")]
    distance = 1.5 if args.quick else args.distance
    scenario = lane_course(distance)
    rows = []
    print(f"{'seed':>4s} {'dist_m':>7s} {'fell':>5s} {'drift_%':>8s} {'yaw_deg':>8s} "
          f"{'odo_%':>7s} {'odo_yaw':>8s} {'imu_yaw':>8s} {'nees':>6s} {'>99%':>6s} "
          f"{'upd_us':>7s} {'wall_s':>7s}")
    for seed in seeds:
        started = time.perf_counter()
        log = walk(scenario, distance, seed, gyro_bias_z_dps=args.gyro_bias_z)
        row = figures(log)
        row["fell"] = float(log.fell)
        rows.append(row)
        print(f"{seed:4d} {row['distance_m']:7.2f} {log.fell!s:>5s} {row['drift_percent']:8.3f} "
              f"{row['yaw_drift_deg']:8.3f} {row['legodometry_drift_percent']:7.3f} "
              f"{row['legodometry_yaw_drift_deg']:8.3f} {row['imu_yaw_drift_deg']:8.2f} "
              f"{row['nees_mean']:6.2f} {row['nees_above_99_fraction']:6.3f} "
              f"{row['update_median_us']:7.0f} {time.perf_counter() - started:7.1f}",
              flush=True)
    worst = {key: max(r[key] for r in rows) for key in (
        "drift_percent", "yaw_drift_deg", "legodometry_drift_percent",
        "legodometry_yaw_drift_deg", "imu_yaw_drift_deg", "nees_mean",
        "nees_above_99_fraction", "update_p99_us", "update_cpu_p99_us")}
    out = {**{k: round(v, 4) for k, v in worst.items()},
           "distance_m": round(min(r["distance_m"] for r in rows), 3),
           "update_median_us": round(float(np.median([r["update_median_us"] for r in rows])), 1),
           "falls": int(sum(r["fell"] for r in rows)), "runs": len(rows)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
