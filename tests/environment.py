"""Tests that need something of the machine (root, systemd-analyze, iproute2) say so.

:func:`missing` skips such a test with a reason starting ``needs``, which the
root conftest counts in a line of its own at the end of the run; in CI (``CI``
set, as ``.ci/run`` runs: as root on a Debian image with systemd and
iproute2), where these tests can run, it fails instead of skipping.
"""

from __future__ import annotations

import os

import pytest

PREFIX = "needs "  # every environment skip's reason starts with this


def missing(what: str) -> None:
    """Skip (or in CI fail) the running test: the machine lacks ``what``."""
    reason = f"{PREFIX}{what}"
    if os.environ.get("CI"):
        pytest.fail(f"{reason}: CI runs as root with systemd and iproute2, so this must run")
    pytest.skip(reason)
