"""Whole-suite hooks: environment skips reported on a line of their own."""

from __future__ import annotations

from typing import Any

from tests.environment import PREFIX


def pytest_terminal_summary(terminalreporter: Any) -> None:
    """Count the tests that did not run for lack of root, systemd-analyze or iproute2."""
    reasons: dict[str, int] = {}
    for report in terminalreporter.stats.get("skipped", []):
        longrepr = getattr(report, "longrepr", None)
        reason = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else ""
        reason = reason.removeprefix("Skipped: ")
        if reason.startswith(PREFIX):
            reasons[reason] = reasons.get(reason, 0) + 1
    if reasons:
        terminalreporter.write_sep("=", "not run on this machine", yellow=True)
        for reason, count in sorted(reasons.items()):
            terminalreporter.write_line(f"{count} test(s) skipped: {reason}")
