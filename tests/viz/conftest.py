"""Shared helpers of the viewer tests: the daemons' own polling helper."""

from tests.daemons.conftest import wait_until

__all__ = ["wait_until"]
