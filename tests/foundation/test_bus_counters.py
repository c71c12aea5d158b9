"""The bus's counters stay exact when Zenoh callback threads, publishers and the heartbeat race.

A heartbeat reports ``dropped.*``, ``received.*``, ``skipped.*`` and
``sent.*``. On a ``collections.Counter``, two threads counting a key new to it
both read 0 (``__missing__`` is Python, a thread switch can fall inside) and
one update is lost: with the old counters the first test lost 1-6 of 20,000
keys a run. The bus here is the real :class:`runtime.bus.Bus`; only the Zenoh
session is a stand-in that hands the test the subscriber's callback, so that
several threads deliver samples at once, as Zenoh's do.
"""

import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest

from protocol import Heartbeat, Keys
from runtime.bus import Bus, BusCounters

THREADS = 4
SAMPLES_PER_THREAD = 20_000
JOIN_TIMEOUT_S = 30.0  # [s] each thread; the whole test runs well under a second


@dataclass
class _Payload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class _Sample:
    key_expr: str
    payload: _Payload


class _Declared:
    def undeclare(self) -> None:
        pass


class _CallbackSession:
    """Declares subscribers by remembering their callbacks (publishers are not used here)."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Any] = {}

    def declare_subscriber(self, key: str, callback: Any) -> _Declared:
        self.callbacks[key] = callback
        return _Declared()


def _run_threads(targets: list[Any]) -> None:
    threads = [threading.Thread(target=t, daemon=True) for t in targets]
    for t in threads:
        t.start()
    for t in threads:
        t.join(JOIN_TIMEOUT_S)
        assert not t.is_alive(), "a counting thread did not finish"


@pytest.fixture
def eager_thread_switches() -> Iterator[None]:
    """Switch threads every microsecond (default 5 ms): the race of two counting threads is hit."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(before)


def test_concurrent_callbacks_count_every_sample(eager_thread_switches: None) -> None:
    keys = Keys("nao")
    session = _CallbackSession()
    bus = Bus(session, keys, "test")
    accepting = threading.Event()  # clear: samples are skipped undecoded, counted by key
    bus.subscribe("stairs/nao/v1/test/**", Heartbeat, lambda _e, _m: None,
                  wanted=accepting.is_set)
    on_sample = session.callbacks["stairs/nao/v1/test/**"]

    def deliver() -> None:
        # Every thread counts the same keys, each new to the counters when the first one comes.
        for i in range(SAMPLES_PER_THREAD):
            on_sample(_Sample(f"stairs/nao/v1/test/k{i}", _Payload(b"")))

    _run_threads([deliver] * THREADS)
    counts = dict(bus.counters)
    assert len(counts) == SAMPLES_PER_THREAD
    lost = {k: v for k, v in counts.items() if v != THREADS}
    assert lost == {}, f"{len(lost)} of {SAMPLES_PER_THREAD} counters lost updates"


def test_refused_samples_counted_exactly_while_the_heartbeat_copies(
        eager_thread_switches: None) -> None:
    keys = Keys("nao")
    session = _CallbackSession()
    bus = Bus(session, keys, "test")
    bus.subscribe(keys.robot_state, Heartbeat, lambda _e, _m: None)
    on_sample = session.callbacks[keys.robot_state]
    stop = threading.Event()
    copies: list[int] = []

    def deliver() -> None:
        for _ in range(SAMPLES_PER_THREAD):
            on_sample(_Sample(keys.robot_state, _Payload(b"\xc1 junk")))

    def heartbeat_copies() -> None:  # what runtime/daemons/base.py's heartbeat does
        while not stop.is_set():
            copies.append(sum(v for k, v in dict(bus.counters).items()
                              if k.startswith("dropped.")))

    reader = threading.Thread(target=heartbeat_copies, daemon=True)
    reader.start()
    _run_threads([deliver] * THREADS)
    stop.set()
    reader.join(JOIN_TIMEOUT_S)
    assert bus.counters["dropped.invalid"] == THREADS * SAMPLES_PER_THREAD
    assert copies == sorted(copies)  # a heartbeat never reports fewer than the one before


def test_adds_from_many_threads_are_never_lost() -> None:
    counters = BusCounters()

    def add_many() -> None:
        for _ in range(20_000):
            counters.add("sent.RobotState")
            counters.raise_to("largest", 7)

    _run_threads([add_many] * THREADS)
    assert counters["sent.RobotState"] == THREADS * 20_000
    assert dict(counters) == {"sent.RobotState": THREADS * 20_000, "largest": 7}
    assert counters["never"] == 0 and "never" not in dict(counters)
