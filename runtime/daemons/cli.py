"""Run one daemon: ``stairs daemon {planner,gait,viz} --config FILE [--set key=value]``.

This is what the systemd units in ``config/systemd/`` start. The configuration
is validated before anything opens (a bad key is a one-line error, exit 2).

``--warm-up`` compiles every JIT kernel the daemon uses (numba keeps the
machine code in its on-disk cache) and exits without opening the bus: `make`
runs it after installing, so that a fresh install's first start (and its first
plan) does not spend a minute compiling.
"""

from __future__ import annotations

import argparse
import importlib
import os
from typing import Any

from runtime.config import load_config
from runtime.service import setup_logging

# daemon name -> (module, config class, service class)
DAEMONS: dict[str, tuple[str, str, str]] = {
    "planner": ("runtime.daemons.planner", "PlannerDaemonConfig", "PlannerDaemon"),
    "gait": ("runtime.daemons.gait", "GaitDaemonConfig", "GaitDaemon"),
    "viz": ("runtime.daemons.viz", "VizConfig", "VizBridge"),
}


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Arguments of ``stairs daemon``."""
    parser.add_argument("daemon", choices=sorted(DAEMONS), help="which daemon to run")
    parser.add_argument("--config", help="daemon TOML file (default: built-in defaults)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one setting (repeatable), e.g. --set bus.robot=nao2")
    parser.add_argument("--warm-up", action="store_true",
                        help="compile and cache the daemon's kernels, then exit (no bus)")


def load_daemon(name: str, config_path: str | None, overrides: list[str]) -> Any:
    """Build the named daemon from its validated configuration."""
    module_name, config_name, service_name = DAEMONS[name]
    module = importlib.import_module(module_name)
    config = load_config(getattr(module, config_name), config_path, overrides)
    base_dir = os.path.dirname(os.path.abspath(config_path)) if config_path else ""
    return getattr(module, service_name)(config, base_dir=base_dir), config


def run(args: argparse.Namespace) -> int:
    """Validate the configuration, then run the daemon until SIGTERM/SIGINT."""
    service, config = load_daemon(args.daemon, args.config, args.set)
    setup_logging(getattr(config, "log_level", "INFO"))
    if args.warm_up:
        warm_up = getattr(service, "warm_up", None)
        if warm_up is not None:  # daemons without JIT kernels have nothing to compile
            warm_up()
        return 0
    return int(service.run())
