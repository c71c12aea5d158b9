"""`stairs` subcommands provided by the simulator (registered as entry points)."""
