"""Simulator benchmark: where one 10 ms control period of the simulated NAO goes, in one process.

    python bench/sim_physics.py [--quick] [--scenario FILE] [--set KEY=VALUE ...]

``--set`` changes a physics setting (``SimParams``, as ``config/sim.toml``'s
``[physics]`` table names it: ``--set solver_iterations=25``), to see what a
change of the physics would buy; the defaults are the physics the stack runs.

Walks a scenario's hand-written footsteps in closed loop (robot_sim.closed_loop:
the walking controller and the simulator in one process, no bus) and charges
this thread's CPU time per control period to:

- ``physics_cpu_ms``: ``pybullet.stepSimulation``, 10 steps of 1 ms (the
  physics itself: 50 solver iterations over contacts, joint motors and limits);
- ``sim_overhead_cpu_ms``: the rest of ``NaoSim.step_control`` and one
  ground-truth reading (motor commands, the drivers' sample with its sensor
  errors, the fall check);
- ``controller_cpu_ms``: the gait's tick (MPC, swing, IK), for scale.

``physics_realtime_factor_bound`` is what physics alone allows on one free
core (10 ms over ``physics_cpu_ms``): the lockstep stack cannot run faster.
Prints a table, then (last line) one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from protocol.errors import ConfigError, ScenarioError
from protocol.scenario import load_scenario
from robot_sim import nao
from robot_sim.closed_loop import run_closed_loop
from runtime.config import load_config
from runtime.gait.controller import WalkingController

CONTROL_PERIOD_MS = 10.0


class CpuMeter:
    """Sums this thread's CPU time spent inside the wrapped callables."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, name: str, function: Callable[..., Any]) -> Callable[..., Any]:
        """``function`` timed under ``name``."""
        self.seconds[name], self.calls[name] = 0.0, 0

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.thread_time()
            try:
                return function(*args, **kwargs)
            finally:
                self.seconds[name] += time.thread_time() - start
                self.calls[name] += 1
        return timed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 s of simulated walking")
    parser.add_argument("--scenario", default="config/scenarios/simple-staircase-4cm.toml")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a physics setting (SimParams), repeatable")
    args = parser.parse_args()
    try:
        scenario = load_scenario(args.scenario)
        params = load_config(nao.SimParams, None, args.set)
    except (ConfigError, ScenarioError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    meter = CpuMeter()
    step_simulation = nao.pb.stepSimulation
    step_control = nao.NaoSim.step_control
    ground_truth = nao.NaoSim.ground_truth
    controller_tick = WalkingController.tick
    nao.pb.stepSimulation = meter.wrap("physics", step_simulation)  # type: ignore[attr-defined]
    nao.NaoSim.step_control = meter.wrap("step_control", step_control)  # type: ignore[method-assign]
    nao.NaoSim.ground_truth = meter.wrap("ground_truth", ground_truth)  # type: ignore[method-assign]
    WalkingController.tick = meter.wrap("controller", controller_tick)  # type: ignore[method-assign]
    try:
        started = time.perf_counter()
        result = run_closed_loop(scenario, sim_params=params,
                                 max_time=3.0 if args.quick else None)
        wall_s = time.perf_counter() - started
    finally:
        nao.pb.stepSimulation = step_simulation  # type: ignore[attr-defined]
        nao.NaoSim.step_control = step_control  # type: ignore[method-assign]
        nao.NaoSim.ground_truth = ground_truth  # type: ignore[method-assign]
        WalkingController.tick = controller_tick  # type: ignore[method-assign]
    periods = meter.calls["step_control"]  # the spawn's settling periods included
    per_period = {name: seconds / periods * 1e3 for name, seconds in meter.seconds.items()}
    physics = per_period["physics"]
    figures = {
        "physics_cpu_ms": round(physics, 3),
        "sim_overhead_cpu_ms": round(per_period["step_control"] + per_period["ground_truth"]
                                     - physics, 3),
        "controller_cpu_ms": round(meter.seconds["controller"]
                                   / max(1, meter.calls["controller"]) * 1e3, 3),
        "physics_steps_per_period": round(meter.calls["physics"] / periods, 2),
        "physics_realtime_factor_bound": round(CONTROL_PERIOD_MS / physics, 2),
        "periods": periods,
        "walked_sim_s": round(result.sim_time_s, 2),
        "fell": result.fell,
        "wall_s": round(wall_s, 1),
        "load_average": round(os.getloadavg()[0], 2),
        "settings": " ".join(args.set) or "defaults",
    }
    print(f"simulator per 10 ms control period, CPU of this thread ({scenario.name}, "
          f"closed loop in one process)")
    print(f"{'figure':32s} value")
    for key, value in figures.items():
        print(f"{key:32s} {value}")
    print(json.dumps(figures, default=lambda v: bool(v) if isinstance(v, np.bool_) else str(v)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
