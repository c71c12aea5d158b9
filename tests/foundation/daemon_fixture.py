"""A minimal daemon on the real service base, run as a subprocess by the tests.

Usage: python daemon_fixture.py PORT MODE, MODE one of "ok" (normal loop),
"stall" (the main loop hangs after 0.5 s), "fail" (setup raises).
"""

import sys
import time

from runtime.service import BusConfig, Service, setup_logging


class FixtureService(Service):
    def __init__(self, port: int, mode: str) -> None:
        super().__init__("fixture", BusConfig(listen=(f"tcp/127.0.0.1:{port}",)))
        self.mode = mode
        self.t0 = time.monotonic()

    def setup(self) -> None:
        if self.mode == "fail":
            raise RuntimeError("setup failed on purpose")
        self.publisher = self.session.declare_publisher("stairs/test/v1/fixture")

    def step(self) -> None:
        if self.mode == "stall" and time.monotonic() - self.t0 > 0.5:
            time.sleep(3600)
        self.publisher.put(b"tick")
        self.stop_event.wait(0.02)

    def teardown(self) -> None:
        self.publisher.undeclare()


if __name__ == "__main__":
    setup_logging("INFO")
    sys.exit(FixtureService(int(sys.argv[1]), sys.argv[2]).run())
