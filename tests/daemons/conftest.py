import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until(predicate: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def run_service() -> Iterator[Callable[[Any], threading.Thread]]:
    """Run Service objects in threads; stop them all at the end of the test."""
    started: list[tuple[Any, threading.Thread]] = []

    def start(service: Any) -> threading.Thread:
        thread = threading.Thread(target=service.run, daemon=True)
        thread.start()
        started.append((service, thread))
        return thread

    yield start
    for service, thread in started:
        service.request_stop("test over")
        thread.join(5.0)
        assert not thread.is_alive(), f"{service.name} did not stop within 5 s"
