"""Typed publish/subscribe over a Zenoh session with the protocol's codec.

A daemon never dies of a malformed message: :meth:`Bus.subscribe` decodes in
the Zenoh callback thread, drops (counts and logs, rate-limited) anything the
codec refuses or of the wrong type, and shields the daemon from exceptions in
its own callback. :class:`Latest` keeps only the newest message of a key,
which is what a control loop wants ("read the newest robot state").

Large messages can go through Zenoh shared memory (:class:`ShmPool`): to a
subscriber on the same host the payload is the publisher's shared buffer, not
a copy through the socket; to one on another host (or with shared memory off)
Zenoh sends the same bytes over TCP, so the wire format does not change.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar

from protocol import Envelope, Keys, Message, ProtocolError, decode_envelope, encode
from protocol.keys import DEFAULT_QOS, TOPIC_QOS, TopicQos
from runtime.daemons.counters import SharedCounters

M = TypeVar("M", bound=Message)

LOG_EVERY = 100  # log the 1st, then every 100th drop of the same kind


class BusCounters(SharedCounters):
    """The bus's counters (``sent.*``, ``received.*``, ``dropped.*``, ...), safe across threads.

    Zenoh callback threads, publishing threads and the heartbeat thread all
    touch them: :meth:`add` is one locked step (``counters[k] += 1`` on a
    ``Counter`` is a read and a write that two threads can interleave), and
    ``dict(counters)`` reads a snapshot (iterating a dict while a callback
    inserts a new key raises "dictionary changed size during iteration").
    """

    def __setitem__(self, name: str, value: int) -> None:
        with self._lock:
            self._values[name] = int(value)

    def keys(self) -> list[str]:
        """The names counted so far (a copy: ``dict(counters)`` works on any thread)."""
        with self._lock:
            return list(self._values)

    def items(self) -> list[tuple[str, int]]:
        """(name, value) of every counter, taken at one moment."""
        return list(self.snapshot().items())

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def __len__(self) -> int:
        with self._lock:
            return len(self._values)


class ShmPool:
    """A Zenoh shared-memory pool for one publisher's encoded messages.

    :meth:`wrap` copies an encoded message into a buffer of the pool; put on
    the bus, that buffer reaches subscribers on this host as shared memory.
    Buffers return to the pool when every subscriber has dropped its sample.
    """

    def __init__(self, size_bytes: int) -> None:
        from zenoh import shm  # absent from a zenoh built without shared memory

        self.size_bytes = size_bytes
        self._shm = shm
        self._provider = shm.ShmProvider.default_backend(size_bytes)

    def wrap(self, data: bytes) -> Any | None:
        """A shared buffer holding ``data``, or None when the pool has no room for it."""
        try:
            buffer = self._provider.alloc(len(data), self._shm.GarbageCollect())
        except Exception:  # zenoh.ZError "out of memory": subscribers still hold every buffer
            return None
        buffer[0:len(data)] = data
        return buffer


class TypedPublisher(Generic[M]):
    """A Zenoh publisher of one message type with its own sequence numbers."""

    def __init__(self, bus: Bus, key: str, message_type: type[M], qos: TopicQos,
                 shm: ShmPool | None = None) -> None:
        import zenoh

        self.key = key
        self.message_type = message_type
        self.qos = qos
        self._bus = bus
        self._seq = 0  # SPEC 3.4: one counter per (sender, key), from 0
        self._lock = threading.Lock()
        self._shm = shm
        self._publisher = bus.session.declare_publisher(
            key, express=qos.express, priority=getattr(zenoh.Priority, qos.priority.upper()),
            congestion_control=getattr(zenoh.CongestionControl, qos.congestion.upper()),
            reliability=zenoh.Reliability.RELIABLE)

    def put(self, message: M) -> int:
        """Encode and publish ``message``; return its sequence number."""
        if not isinstance(message, self.message_type):
            raise TypeError(f"{self.key} carries {self.message_type.__name__}, "
                            f"not {type(message).__name__}")
        with self._lock:
            seq = self._seq
            self._seq += 1
        data = encode(message, seq=seq, sender=self._bus.sender)
        payload: Any = data
        if self._shm is not None:
            payload = self._shm.wrap(data)
            if payload is None:  # pool exhausted: the same bytes, copied by zenoh
                payload = data
                self._bus.counters.add(f"shm_full.{self.message_type.TYPE}")
        self._publisher.put(payload)
        self._bus.counters.add(f"sent.{self.message_type.TYPE}")
        return seq

    def has_subscribers(self) -> bool:
        """Whether any subscriber matches the key now (True where zenoh cannot tell)."""
        try:
            return bool(self._publisher.matching_status.matching)
        except Exception:  # no matching status in this zenoh: assume someone listens
            return True

    def undeclare(self) -> None:
        """Release the publisher."""
        self._publisher.undeclare()


class Latest(Generic[M]):
    """The newest message received on one key, with a wake-up event."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._message: M | None = None
        self._envelope: Envelope | None = None
        self.received = 0
        self.event = threading.Event()
        self.received_at = 0.0  # [s] time.monotonic() of the newest message

    def put(self, envelope: Envelope, message: M) -> None:
        """Store a message (called from the subscriber thread)."""
        with self._lock:
            self._message, self._envelope = message, envelope
            self.received += 1
            self.received_at = time.monotonic()
        self.event.set()

    def get(self) -> M | None:
        """The newest message, or None before the first one."""
        with self._lock:
            return self._message

    def take(self) -> M | None:
        """Return the newest message if one arrived since the last call, else None."""
        with self._lock:
            message, self._message = self._message, None
            self.event.clear()
            return message

    def wait(self, timeout: float) -> bool:
        """Wait until a message arrives (True) or ``timeout`` [s] passes (False)."""
        return self.event.wait(timeout)


class Bus:
    """The daemon's view of the bus: typed publishers and validated subscriptions."""

    def __init__(self, session: Any, keys: Keys, sender: str,
                 log: logging.Logger | None = None) -> None:
        self.session = session
        self.keys = keys
        self.sender = sender
        self.log = log or logging.getLogger(sender)
        self.counters = BusCounters()
        self._declared: list[Any] = []

    def qos_of(self, key: str) -> TopicQos:
        """The contract's QoS of ``key`` (``protocol.keys.TOPIC_QOS``; others: the default)."""
        try:
            return TOPIC_QOS.get(self.keys.topic_of(key), DEFAULT_QOS)
        except ProtocolError:  # not a key of this robot (a test's, a tool's)
            return DEFAULT_QOS

    def publisher(self, key: str, message_type: type[M], *, express: bool | None = None,
                  shm_bytes: int = 0) -> TypedPublisher[M]:
        """Declare a publisher of ``message_type`` on ``key`` with the key's QoS (SPEC 2.2).

        ``express`` given overrides the key's. ``shm_bytes`` > 0 puts its messages
        through a shared-memory pool of that size [bytes] (see :class:`ShmPool`);
        without shared memory in this zenoh they go as bytes, logged once.
        """
        shm = None
        if shm_bytes > 0:
            try:
                shm = ShmPool(shm_bytes)
            except Exception as exc:  # ModuleNotFoundError (zenoh without SHM), ZError
                self.log.warning("no shared memory for %s (%s): sent as bytes", key, exc)
        qos = self.qos_of(key)
        if express is not None and express != qos.express:
            qos = TopicQos(qos.priority, qos.congestion, express)
        publisher = TypedPublisher(self, key, message_type, qos, shm)
        self._declared.append(publisher)
        return publisher

    def _drop(self, kind: str, key: str, detail: str) -> None:
        count = self.counters.add(f"dropped.{kind}")
        if count == 1 or count % LOG_EVERY == 0:
            self.log.warning("dropped message on %s (%s, %d so far): %s", key, kind, count,
                             detail)

    def subscribe(self, key: str, message_type: type[M] | tuple[type[M], ...],
                  callback: Callable[[Envelope, M], None], *,
                  wanted: Callable[[], bool] | None = None) -> Any:
        """Call ``callback(envelope, message)`` for each valid message of the type(s).

        With ``wanted``, a sample arriving while ``wanted()`` is False is not
        decoded at all (counted as ``skipped.<last key segment>``): a rate-limited
        consumer of large messages pays nothing for those it would throw away.
        """
        types = message_type if isinstance(message_type, tuple) else (message_type,)

        def on_sample(sample: Any) -> None:
            key_str = str(sample.key_expr)
            if wanted is not None and not wanted():
                self.counters.add(f"skipped.{key_str.rsplit('/', 1)[-1]}")
                return
            try:
                envelope, message = decode_envelope(sample.payload.to_bytes())
            except ProtocolError as exc:
                self._drop("invalid", key_str, str(exc))
                return
            if not isinstance(message, types):
                self._drop("wrong_type", key_str, f"got {type(message).__name__}")
                return
            self.counters.add(f"received.{message.TYPE}")
            try:
                callback(envelope, message)  # type: ignore[arg-type]
            except Exception:
                self.counters.add("callback_errors")
                self.log.exception("error handling %s from %s", message.TYPE, envelope.sender)

        subscriber = self.session.declare_subscriber(key, on_sample)
        self._declared.append(subscriber)
        return subscriber

    def latest(self, key: str, message_type: type[M]) -> Latest[M]:
        """Subscribe to ``key`` keeping only the newest message."""
        box: Latest[M] = Latest()
        self.subscribe(key, message_type, box.put)
        return box

    def close(self) -> None:
        """Undeclare everything this bus declared."""
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:  # a closed session already dropped it
                pass
        self._declared.clear()
