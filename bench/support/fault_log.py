"""What the fault benchmark's phases share: a progress line, and which children crashed."""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tests.reliability.harness import DaemonProcess


def crashed(children: dict[str, DaemonProcess]) -> list[str]:
    """Children that died on their own: a non-zero exit (0 is a clean stop, asked by a signal)."""
    out = []
    for name, child in children.items():
        code = child.proc.poll()
        if code is not None and code != 0:
            out.append(f"{name} (exit {code})")
        elif code == 0:
            log(f"{name} was stopped from outside (exit 0)")
    return out


def log(text: str) -> None:
    """One progress line on stderr (the table and the JSON go to stdout)."""
    print(f"[faults {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)
