"""Run the gait MPC alone over a footstep plan (no simulator) and write the trajectory.

``stairs gait --plan PLAN.json --out TRAJ.npz`` (DESIGN 4.3): reads the JSON
that ``stairs plan --json`` prints, writes ``t``, ``com``, ``zmp``,
``left_foot``, ``right_foot``, ``support``, and a plot (like thesis Fig.
5.4/5.6) next to it as ``TRAJ.png``.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from protocol.errors import InputError
from runtime.config import load_config
from runtime.gait.generator import run_offline
from runtime.gait.params import SIMULATED_NAO_GAIT, GaitParams
from runtime.gait.plan import load_plan
from runtime.gait.plot import plot_gait


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Declare the ``stairs gait`` options."""
    parser.add_argument("--plan", required=True, help="plan JSON (output of `stairs plan --json`)")
    parser.add_argument("--out", required=True, help="trajectory .npz to write")
    parser.add_argument("--config", default=None, help="gait TOML (GaitParams)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a gait parameter, e.g. mpc.omega=6.0")
    parser.add_argument("--preset", choices=("thesis", "simulated-nao"), default="thesis",
                        help="thesis defaults, or the values the simulated NAO walks with "
                             "(runtime.gait.params.SIMULATED_NAO_GAIT); --set applies on top")
    parser.add_argument("--settle", type=float, default=1.0,
                        help="seconds simulated after the last step [s]")
    parser.add_argument("--no-plot", action="store_true", help="do not write the PNG")


def run(args: argparse.Namespace) -> int:
    """Run the MPC over the plan; 0 on success, 2 on bad input."""
    preset = list(SIMULATED_NAO_GAIT) if args.preset == "simulated-nao" else []
    params = load_config(GaitParams, args.config, [*preset, *args.set])
    if not np.isfinite(args.settle) or args.settle < 0.0:
        raise InputError(f"must be >= 0, got {args.settle}", field="--settle")
    plan = load_plan(args.plan, default_apex=params.swing.default_apex)
    out = os.fspath(args.out)
    if not out.endswith(".npz"):
        raise InputError(f"must end with .npz, got {out!r}", field="--out")
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        raise InputError(f"folder does not exist: {folder}", field="--out")
    trajectory = run_offline(plan, params, settle=args.settle)
    np.savez(out, **trajectory.arrays())  # type: ignore[arg-type]
    message = (f"stairs gait: {len(plan.footsteps)} footsteps, {trajectory.t[-1]:.2f} s, "
               f"{len(trajectory.t)} samples -> {out}")
    if not args.no_plot:
        png = out[: -len(".npz")] + ".png"
        plot_gait(png, trajectory.t, trajectory.com, trajectory.zmp, trajectory.left_foot,
                  trajectory.right_foot, trajectory.support,
                  title=os.path.basename(os.fspath(args.plan)),
                  zmp_box_z=params.mpc.box_z)
        message += f", plot {png}"
    if trajectory.failures:
        message += f" ({trajectory.failures} QP failures, shifted solution used)"
    print(message, file=sys.stdout)
    return 0
