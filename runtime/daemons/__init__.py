"""The daemons: algorithms wrapped with the bus, timing, logging and error handling."""
