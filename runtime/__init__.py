"""The stairs runtime: daemons and their pure algorithms (mapping, planning, gait)."""
