"""A bounded queue between a Zenoh callback and a daemon loop that drops the oldest item.

A flood of requests must neither grow memory nor block the callback thread (a
blocked callback stalls every subscription of the session). When the queue is
full the oldest item is pushed out and handed back to the caller, which
answers it (a refused goal, a refused plan) and counts it.
"""

from __future__ import annotations

import collections
import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class DropOldestQueue(Generic[T]):
    """FIFO of at most ``maxsize`` items; :meth:`put` on a full queue evicts the oldest."""

    def __init__(self, maxsize: int) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.maxsize = maxsize
        self._items: collections.deque[T] = collections.deque()
        self._ready = threading.Condition()
        self.dropped = 0  # items evicted since creation

    def put(self, item: T) -> T | None:
        """Append ``item``; return the evicted oldest item when the queue was full, else None."""
        with self._ready:
            evicted = None
            if len(self._items) >= self.maxsize:
                evicted = self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._ready.notify()
            return evicted

    def get(self, timeout: float) -> T | None:
        """The oldest item, waiting up to ``timeout`` [s]; None when none came."""
        with self._ready:
            if not self._items:
                self._ready.wait(timeout)
            return self._items.popleft() if self._items else None

    def drain(self) -> list[T]:
        """Take every queued item (oldest first)."""
        with self._ready:
            items = list(self._items)
            self._items.clear()
            return items

    def __len__(self) -> int:
        with self._ready:
            return len(self._items)
