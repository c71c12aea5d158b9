"""Named integer counters that several threads of a daemon update.

``stats[key] += 1`` on a plain dict is a read, an add and a write: two
threads (a Zenoh callback and a worker) can interleave between them and one
update is lost. Every update here takes a lock, and readers get a snapshot.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable


class SharedCounters:
    """Counters updated from any thread; ``counters[name]`` reads one (0 when never set)."""

    def __init__(self, names: Iterable[str] = ()) -> None:
        self._lock = threading.Lock()
        self._values: dict[str, int] = dict.fromkeys(names, 0)

    def add(self, name: str, amount: int = 1) -> int:
        """Add ``amount`` to ``name``; return the new value."""
        with self._lock:
            value = self._values.get(name, 0) + int(amount)
            self._values[name] = value
            return value

    def raise_to(self, name: str, value: int) -> None:
        """Set ``name`` to ``value`` if that is larger (a running maximum)."""
        with self._lock:
            if int(value) > self._values.get(name, 0):
                self._values[name] = int(value)

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._values.get(name, 0)

    def snapshot(self) -> dict[str, int]:
        """A copy of every counter."""
        with self._lock:
            return dict(self._values)
