"""Plain Zenoh sessions for the lease experiment of docs/reliability.md ("The link cut").

A (the PC), B (the robot's gait: connected to A, listening on loopback) and C
(the robot's simulator: connected to B on loopback), no daemon code. run.sh
starts A in one network namespace, B and C in another, and cuts the veth 4 s
in. B prints once a second how many of C's samples it got, and A's liveliness;
C how many of B's. ``REDECLARE=1``: B declares its subscriber again 0.5 s
after A's token goes (``UNDECLARE=1``: and undeclares the old one);
``BSIZE``: the payload B sends A [bytes]; ``GOSSIP=0``: gossip scouting off (the secured
configs' setting); ``MUTUAL=0``: B does not dial A (only A dials B); ``OPEN_TIMEOUT``,
``ACCEPT_TIMEOUT`` [ms]: Zenoh's transport/unicast open and accept timeouts; ``DIAL_D=1``:
B also dials D, another peer on A's side (run.sh starts D when it is set), as the
secured two-host configs have the gait dial the PC's viz. Usage: ``peer.py A|B|C
SECONDS``.
"""

import json
import os
import sys
import threading
import time
from typing import Any

import zenoh


def config(listen: list[str], connect: list[str]) -> Any:
    """Peer mode, no multicast, no shared memory, the shipped two-host 3 s lease."""
    c = zenoh.Config()
    for key, value in (("mode", '"peer"'), ("scouting/multicast/enabled", "false"),
                       ("transport/shared_memory/enabled", "false"),
                       ("transport/link/tx/lease", "3000"),
                       ("listen/endpoints", json.dumps(listen)),
                       ("connect/endpoints", json.dumps(connect))):
        c.insert_json5(key, value)
    for env, key in (("OPEN_TIMEOUT", "transport/unicast/open_timeout"),
                     ("ACCEPT_TIMEOUT", "transport/unicast/accept_timeout")):
        if os.environ.get(env):
            c.insert_json5(key, os.environ[env])
    if os.environ.get("GOSSIP") == "0":
        c.insert_json5("scouting/gossip/enabled", "false")
    return c


def run_a() -> None:
    """The PC: a subscriber of B's data, a token, its own data to B."""
    s = zenoh.open(config(["tcp/192.0.2.10:7447"], ["tcp/192.0.2.20:7448"]))
    kept = [s.declare_subscriber("t/b2a", lambda _x: None),  # dropped, they would undeclare
            s.liveliness().declare_token("t/alive/A")]
    pub = s.declare_publisher("t/a2b")
    while kept:
        pub.put(b"x" * 2000)
        time.sleep(0.02)


def run_b(seconds: float) -> None:
    """The robot's gait: hears C, watches A's token, publishes to A and C at 100 Hz."""
    dials = [] if os.environ.get("MUTUAL") == "0" else ["tcp/192.0.2.10:7447"]
    if os.environ.get("DIAL_D"):
        dials.append("tcp/192.0.2.10:7450")
    s = zenoh.open(config(["tcp/192.0.2.20:7448", "tcp/127.0.0.1:7451"], dials))
    got = [0]

    def count(_sample: Any) -> None:
        got[0] += 1

    subs = [s.declare_subscriber("t/c2b", count)]

    def on_token(sample: Any) -> None:
        print(f"{time.monotonic():.2f} B liveliness {sample.kind} {sample.key_expr}", flush=True)
        if os.environ.get("REDECLARE") and sample.kind == zenoh.SampleKind.DELETE:
            def again() -> None:
                time.sleep(0.5)
                subs.append(s.declare_subscriber("t/c2b", count))
                if os.environ.get("UNDECLARE"):
                    subs.pop(0).undeclare()
                print("redeclared", flush=True)
            threading.Thread(target=again, daemon=True).start()

    watch = s.liveliness().declare_subscriber("t/alive/**", on_token, history=True)
    to_a = s.declare_publisher("t/b2a", congestion_control=zenoh.CongestionControl.DROP)
    to_c = s.declare_publisher("t/b2c", congestion_control=zenoh.CongestionControl.DROP,
                               express=True)
    size = int(os.environ.get("BSIZE", "2000"))
    last, start = 0, time.monotonic()
    while time.monotonic() - start < seconds:
        t = time.monotonic()
        to_a.put(b"y" * size)
        to_c.put(b"z")
        if time.monotonic() - t > 0.05:
            print(f"{t:.2f} B put blocked {time.monotonic() - t:.2f} s", flush=True)
        time.sleep(0.01)
        if int(t) != last:
            last = int(t)
            print(f"{t:.2f} B got {got[0]} from C", flush=True)
    print("B end", flush=True)
    watch.undeclare()


def run_d() -> None:
    """Another peer on the PC's side (the viz): listens, subscribes to B's data."""
    s = zenoh.open(config(["tcp/192.0.2.10:7450"], []))
    kept = [s.declare_subscriber("t/b2a", lambda _x: None)]
    while kept:
        time.sleep(0.1)


def run_c(seconds: float) -> None:
    """The robot's simulator: publishes to B at 100 Hz, hears B."""
    s = zenoh.open(config(["tcp/127.0.0.1:7449"], ["tcp/127.0.0.1:7451"]))
    got = [0]

    def count(_sample: Any) -> None:
        got[0] += 1

    sub = s.declare_subscriber("t/b2c", count)
    pub = s.declare_publisher("t/c2b", congestion_control=zenoh.CongestionControl.DROP,
                              express=True)
    last, start = 0, time.monotonic()
    while time.monotonic() - start < seconds:
        pub.put(b"s")
        time.sleep(0.01)
        t = time.monotonic()
        if int(t) != last:
            last = int(t)
            print(f"{t:.2f} C got {got[0]} from B", flush=True)
    sub.undeclare()


if __name__ == "__main__":
    role, duration = sys.argv[1], float(sys.argv[2])
    if role == "A":
        run_a()
    elif role == "D":
        run_d()
    elif role == "B":
        run_b(duration)
    else:
        run_c(duration)
