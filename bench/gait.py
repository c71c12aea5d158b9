"""Gait benchmark: one MPC step, one full control tick, memory, and other QP solvers.

    python bench/gait.py [--quick]

Prints a table, then as its LAST line one JSON object (units in key names):
mpc_step_median_ms / mpc_step_p99_ms (QP build from the footstep timeline +
three piqp solves + exact integration), tick_p99_ms (MPC + swing feet + IK +
joint targets), gait_peak_rss_mb (a separate process that imports only the
gait and kinematics and walks a plan), and, for the same recorded QPs, the
median solve time of every solver that imports (piqp, OSQP, ProxQP, DAQP).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from runtime.gait.controller import WalkingController, simulated_nao_params
from runtime.gait.generator import GaitGenerator
from runtime.gait.plan import FootstepPlan, plan_from_steps
from runtime.kinematics.ik import DEFAULT_URDF, urdf_joint_order

TARGETS = {"mpc_step_median_ms": 0.3, "mpc_step_p99_ms": 1.0, "tick_p99_ms": 3.0,
           "mpc_step_cpu_p99_ms": 1.0, "tick_cpu_p99_ms": 3.0, "gait_peak_rss_mb": 250.0}


def walking_plan(steps: int) -> FootstepPlan:
    """Straight walk with 8 cm steps and one 3 cm riser half-way."""
    out = []
    for i in range(steps):
        side = "left" if i % 2 == 0 else "right"
        z = 0.03 if i >= steps // 2 else 0.0
        x = 0.08 * min(i + 1, steps - 1)
        out.append((side, (x, 0.055 if side == "left" else -0.055, z, 0.0)))
    return plan_from_steps((0, 0.055, 0, 0), (0, -0.055, 0, 0), out, apex=0.02)


def stand_joints() -> np.ndarray:
    names, _ = urdf_joint_order(DEFAULT_URDF)
    values = {"HipPitch": -0.35, "KneePitch": 0.70, "AnklePitch": -0.35}
    return np.array([next((v for k, v in values.items() if n.endswith(k) and n[0] in "LR"), 0.0)
                     for n in names])


def percentile_ms(samples: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(samples) * 1e3, q))


def bench_mpc(plan: FootstepPlan, ticks: int) -> tuple[list[float], list[float], list[tuple]]:
    """Time GaitGenerator.tick (build + solve + integrate), wall and thread CPU; record QPs."""
    params = simulated_nao_params().gait
    gen = GaitGenerator(plan, params)
    times, cpu, qps = [], [], []
    p, g, a = gen.mpc.qp_matrices()
    for k in range(ticks):
        if k % 7 == 0:
            t = gen.time
            centres = gen.schedule.zmp_centres(t + gen.mpc.box_offsets)
            for axis, vec in enumerate(gen.mpc.qp_vectors(centres)):
                qps.append((p, vec[0], a[axis], vec[1], g, vec[2], vec[3]))
        start, start_cpu = time.perf_counter(), time.thread_time()
        gen.tick()
        times.append(time.perf_counter() - start)
        cpu.append(time.thread_time() - start_cpu)
        if gen.time > gen.schedule.duration:
            gen = GaitGenerator(plan, params)
    return times, cpu, qps


def bench_tick(plan: FootstepPlan, ticks: int) -> tuple[list[float], list[float]]:
    """Time WalkingController.tick: MPC + swing + IK + joint targets (encoders = commands)."""
    params = simulated_nao_params()
    q0 = stand_joints()
    imu = np.array([0.0, 0.0, 0.0, 1.0])
    ctrl = WalkingController(plan, params, q0)
    times, cpu = [], []
    measured = q0
    for _ in range(ticks):
        start, start_cpu = time.perf_counter(), time.thread_time()
        out = ctrl.tick(measured, imu)
        times.append(time.perf_counter() - start)
        cpu.append(time.thread_time() - start_cpu)
        measured = out.joint_targets
        if ctrl.finished:
            ctrl = WalkingController(plan, params, q0)
            measured = q0
    return times, cpu


def solve_piqp_fresh(qp):
    import piqp
    p, c, a, b, g, hl, hu = qp
    s = piqp.DenseSolver()
    s.settings.eps_abs = s.settings.eps_rel = 1e-6
    s.settings.check_duality_gap = False
    s.setup(p, c, a, b, g, hl, hu)
    s.solve()
    return s.result.x


def make_solvers():
    """name -> callable(qp) -> x, for each solver that imports."""
    solvers = {"piqp (setup each)": solve_piqp_fresh}
    try:
        import osqp
        import scipy.sparse as sp

        def solve_osqp(qp):
            p, c, a, b, g, hl, hu = qp
            m = osqp.OSQP()
            m.setup(sp.csc_matrix(p), c, sp.csc_matrix(np.vstack([a, g])),
                    np.concatenate([b, hl]), np.concatenate([b, hu]), verbose=False,
                    eps_abs=1e-6, eps_rel=1e-6, polishing=True)
            return m.solve().x
        solvers["osqp"] = solve_osqp
    except ImportError:
        pass
    try:
        import proxsuite

        def solve_proxqp(qp):
            p, c, a, b, g, hl, hu = qp
            n = p.shape[0]
            m = proxsuite.proxqp.dense.QP(n, a.shape[0], g.shape[0])
            m.settings.eps_abs = 1e-6
            m.settings.verbose = False
            m.init(p, c, a, b, g, hl, hu)
            m.solve()
            return m.results.x
        solvers["proxqp (dense)"] = solve_proxqp
    except ImportError:
        pass
    try:
        import ctypes

        import daqp

        def solve_daqp(qp):
            p, c, a, b, g, hl, hu = qp
            big = np.vstack([a, g])
            upper = np.concatenate([b, hu])
            lower = np.concatenate([b, hl])
            sense = np.zeros(len(upper), dtype=ctypes.c_int)
            sense[: len(b)] = 5  # equality
            x, *_ = daqp.solve(p, c, big, upper, lower, sense)
            return x
        solvers["daqp"] = solve_daqp
    except ImportError:
        pass
    return solvers


def bench_solvers(qps: list[tuple]) -> dict[str, tuple[float, float]]:
    """Median solve time [ms] and max |x - x_piqp| of each solver on the recorded QPs."""
    reference = [solve_piqp_fresh(qp) for qp in qps]
    out = {}
    for name, solve in make_solvers().items():
        times, errors = [], []
        for qp, ref in zip(qps, reference, strict=True):
            start = time.perf_counter()
            x = solve(qp)
            times.append(time.perf_counter() - start)
            errors.append(float(np.max(np.abs(np.asarray(x) - ref))))
        out[name] = (percentile_ms(times, 50), max(errors))
    return out


RSS_CHILD = """
import resource, sys
import numpy as np
sys.path.insert(0, {root!r})
from bench.gait import walking_plan, stand_joints
from runtime.gait.controller import WalkingController, simulated_nao_params
ctrl = WalkingController(walking_plan(10), simulated_nao_params(), stand_joints())
imu = np.array([0.0, 0.0, 0.0, 1.0]); q = stand_joints()
while not ctrl.finished:
    q = ctrl.tick(q, imu).joint_targets
assert "pybullet" not in sys.modules and "robot_sim" not in sys.modules
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
"""


def gait_peak_rss_mb() -> float:
    """Peak RSS [MB] of a process running only the gait stack over a 10-step plan."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    result = subprocess.run([sys.executable, "-c", RSS_CHILD.format(root=root)],
                            capture_output=True, text=True, check=True, timeout=300)
    return float(result.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run")
    args = parser.parse_args()
    ticks = 400 if args.quick else 3000
    plan = walking_plan(10)
    mpc_times, mpc_cpu, qps = bench_mpc(plan, ticks)
    tick_times, tick_cpu = bench_tick(plan, ticks)
    rss = gait_peak_rss_mb()
    solvers = bench_solvers(qps[: 60 if args.quick else 600])
    figures = {
        "mpc_step_median_ms": round(percentile_ms(mpc_times, 50), 4),
        "mpc_step_p99_ms": round(percentile_ms(mpc_times, 99), 4),
        "tick_median_ms": round(percentile_ms(tick_times, 50), 4),
        "tick_p99_ms": round(percentile_ms(tick_times, 99), 4),
        "mpc_step_cpu_p99_ms": round(percentile_ms(mpc_cpu, 99), 4),
        "tick_cpu_p99_ms": round(percentile_ms(tick_cpu, 99), 4),
        "gait_peak_rss_mb": round(rss, 1),
    }
    print(f"gait benchmark ({'quick' if args.quick else 'full'}: {ticks} ticks, "
          f"{len(qps)} recorded 16-variable QPs; load average {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} cores: wall-clock p99 includes preemption, *_cpu_* is this "
          "thread's CPU time)")
    print(f"{'figure':<28}{'value':>12}{'target':>12}")
    for key, value in figures.items():
        target = TARGETS.get(key)
        print(f"{key:<28}{value:>12.4g}{(f'<= {target:g}' if target else ''):>12}")
    print(f"\n{'solver (same QPs, one axis)':<28}{'median ms':>12}{'max |dx|':>12}")
    for name, (median, err) in solvers.items():
        print(f"{name:<28}{median:>12.4f}{err:>12.2e}")
        key = name.split(" ")[0] + "_solve_median_ms"
        figures[key] = round(median, 4)
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
