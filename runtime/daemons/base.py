"""A daemon on the bus: the service lifecycle plus heartbeat and liveliness.

Every daemon publishes a :class:`~protocol.Heartbeat` at 1 Hz (state word and
its counters: ticks, overruns, drops, errors) and holds a Zenoh liveliness
token, so ``stairs status`` and peers see it come and go within milliseconds
of a crash (the socket closes) or within the lease for a hang.

``rejected_messages`` in every heartbeat counts the messages the daemon
received and refused: undecodable or of the wrong type on a subscribed key
(the bus' ``dropped.*``), plus what the daemon itself refused after decoding
(:meth:`BusDaemon.reject`: a plan that fails validation, a goal that is not
one, a robot state of another robot).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from protocol import Heartbeat, Keys
from runtime.bus import Bus
from runtime.daemons.counters import SharedCounters
from runtime.service import BusConfig, Service

HEARTBEAT_PERIOD_S = 1.0  # [s]


class BusDaemon(Service):
    """A :class:`Service` with a :class:`Bus`, heartbeats and a liveliness token."""

    def __init__(self, name: str, bus: BusConfig, **kwargs: Any) -> None:
        super().__init__(name, bus, **kwargs)
        self.keys = Keys(robot=bus.robot)
        self.state_word = "starting"
        self.bus: Bus | None = None
        self._token: Any = None
        self._heartbeat_thread: threading.Thread | None = None
        self.rejections = SharedCounters()  # reason -> messages refused after decoding

    @property
    def b(self) -> Bus:
        """The bus (available from :meth:`setup_bus` on)."""
        if self.bus is None:
            raise RuntimeError(f"{self.name}: bus used before setup")
        return self.bus

    def setup(self) -> None:
        """Open the bus, then let the subclass declare its entities."""
        self.bus = Bus(self.session, self.keys, self.name, self.log)
        self.setup_bus()
        self._heartbeat = self.b.publisher(self.keys.heartbeat(self.name), Heartbeat)
        self._token = self.session.liveliness().declare_token(self.keys.liveliness(self.name))
        self._heartbeat_thread = threading.Thread(target=self._heartbeat_loop,
                                                  name="heartbeat", daemon=True)
        self._heartbeat_thread.start()
        self.state_word = "ready"

    def setup_bus(self) -> None:
        """Declare publishers and subscribers on ``self.b``."""

    def reject(self, kind: str, amount: int = 1) -> None:
        """Count a received message refused after decoding (any thread)."""
        self.rejections.add(kind, amount)

    def rejected_messages(self) -> int:
        """Every message refused so far: undecodable, wrong type, or refused by the daemon."""
        dropped = sum(v for k, v in dict(self.b.counters).items() if k.startswith("dropped."))
        return int(dropped + sum(self.rejections.snapshot().values()))

    def counters(self) -> dict[str, int]:
        """Counters reported in the heartbeat (subclasses add theirs)."""
        out = dict(self.b.counters)
        out.update({f"rejected.{k}": v for k, v in self.rejections.snapshot().items()})
        out["rejected_messages"] = self.rejected_messages()
        return out

    def _heartbeat_loop(self) -> None:
        while not self.stop_event.wait(HEARTBEAT_PERIOD_S):
            try:
                counters = {k.replace(" ", "_")[:64]: int(v) for k, v in self.counters().items()}
                self._heartbeat.put(Heartbeat(sender=self.name, state=self.state_word,
                                              uptime_s=time.monotonic() - self.started_at,
                                              counters=counters))
                self.notifier.status(f"{self.state_word}; " + ", ".join(
                    f"{k}={v}" for k, v in sorted(counters.items()) if v)[:200])
            except Exception:
                self.log.exception("heartbeat failed")

    def teardown(self) -> None:
        """Undeclare the subclass' entities, the token and the bus."""
        try:
            self.teardown_bus()
        finally:  # whatever the subclass' part did, the rest is released
            if self._heartbeat_thread is not None:
                # it waits on the stop event, set before teardown: this is its last put
                self._heartbeat_thread.join(min(0.5, self.stop_time_left()))
            if self._token is not None:
                try:
                    self._token.undeclare()
                except Exception:  # a session closed under us already dropped it
                    self.log.debug("liveliness token already gone")
            if self.bus is not None:
                self.bus.close()

    def teardown_bus(self) -> None:
        """Release what :meth:`setup_bus` declared beyond the bus itself."""
