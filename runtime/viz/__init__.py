"""Rerun visualisation: what the stack knows, logged on a shared sim-time timeline."""
