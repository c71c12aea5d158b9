"""Simulated Xtion frame rate: render + noise at VGA and QVGA, ray caster beside the GL reference.

Scene: NAO standing at the start of stair-climbing-unknown, camera pose from its
kinematics, in the robot's own pybullet client (terrain and robot in view).
``vga_fps`` / ``qvga_fps`` are for the default camera (``raycast``: numba ray
caster of the collision shapes, on one thread); the same run measures it on all
cores (``*_all_threads_*``) and pybullet's GL renderer, the reference, as EGL
and tiny (``*_egl_*``, ``*_tiny_*``; ``*_gl_*`` is the one the ``"gl"`` choice
takes: EGL at VGA, tiny at QVGA). A frame is the whole capture:
the scene read from pybullet, rendering, and the noise model; ``*_fps`` is of
its wall time, ``*_frame_cpu_median_ms`` its CPU time (on a shared machine the
wall time also holds the waits for a core), ``load_average`` how busy the
machine was.

Then the VGA frame's way to a subscriber in another process, as the simulator
publishes it (``Bus.publisher(..., shm_bytes=...)``) and the planner receives
it (decoded): ``depth_transport_shm_*`` through Zenoh shared memory (one host),
``depth_transport_tcp_*`` with shared memory off on both sides (the path
between two hosts, over loopback TCP here), at 30 Hz, the two alternating in
bursts so that both see the same load from whatever else runs, each burst
from a new subscriber whose first frame (it maps the publisher's pool) is
reported apart (``*_first_frame_max_ms``). Latency is from the publisher's
encode to the decoded frame. Prints a table, then (last
line) one JSON object.
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pybullet as pb

from protocol import DepthFrame, Envelope, Keys
from protocol.scenario import load_scenario
from robot_sim import camera as cam
from robot_sim.estimator import LegOdometry
from robot_sim.nao import NaoSim

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "stair-climbing-unknown.toml"
# (name in the figures, XtionCamera renderer, threads; None: the camera's default)
RENDERERS = (("raycast", "raycast", None), ("raycast_all_threads", "raycast", 0),
             ("egl", "egl", None), ("tiny", "tiny", None))


def measure(client: int, pose: cam.CameraPose, camera: cam.XtionCamera, frames: int
            ) -> tuple[float, float, float]:
    """Median frame time, render time and frame CPU time [s] of ``camera`` in ``client``.

    The CPU time is the process' (all its threads): on a shared machine the wall
    time also holds the waits for a core, the CPU time does not.
    """
    camera.capture(client, pose)  # warm-up (caches; the kernels warmed up at construction)
    total, render, cpu = [], [], []
    for _ in range(frames):
        c0 = time.process_time()
        t0 = time.perf_counter()
        true = camera.render_true_depth(client, pose)
        t1 = time.perf_counter()
        camera.measure(true)
        t2 = time.perf_counter()
        cpu.append(time.process_time() - c0)
        render.append(t1 - t0)
        total.append(t2 - t0)
    return statistics.median(total), statistics.median(render), statistics.median(cpu)


TRANSPORT_RATE_HZ = 30.0  # [Hz] the Xtion's frame rate
TRANSPORT_BURST = 30  # frames of one transport before switching to the other
# each burst's subscriber is new: its first frame also maps the publisher's shared-memory
# pool (23 ms once, against 1.4 ms for the rest): a running stack pays that once per
# subscriber, so the first frame of a burst is reported apart (*_first_frame_max_ms)
WARM_UP_FRAMES = 1


def _receive_frames(port: int, shared_memory: bool, count: int, queue: Any) -> None:
    """Subscriber process: latency [ms] of ``count`` decoded depth frames, into ``queue``."""
    from runtime.bus import Bus
    from runtime.service import BusConfig, open_session

    session = open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",),
                                     listen=("tcp/127.0.0.1:0",), shared_memory=shared_memory))
    latencies: list[float] = []

    def on_frame(envelope: Envelope, _frame: DepthFrame) -> None:
        latencies.append((time.time_ns() - envelope.stamp_ns) / 1e6)

    bus = Bus(session, Keys("nao"), "bench-subscriber")
    bus.subscribe(bus.keys.depth, DepthFrame, on_frame)
    queue.put("ready")
    deadline = time.monotonic() + 4 * count / TRANSPORT_RATE_HZ + 30.0
    while len(latencies) < count + WARM_UP_FRAMES and time.monotonic() < deadline:
        time.sleep(0.05)
    queue.put(latencies[:count + WARM_UP_FRAMES])
    session.close()


def transport_latency(frame: DepthFrame, frames: int) -> dict[str, list[float]]:
    """Latency [ms] of ``frames`` frames each way: shared memory and TCP, in alternate bursts.

    Also, under ``<way>_first``, the latency of each burst's warm-up frame (see
    :data:`WARM_UP_FRAMES`).
    """
    from runtime.bus import Bus
    from runtime.launch import free_tcp_port
    from runtime.service import BusConfig, open_session

    context = multiprocessing.get_context("spawn")
    pool_bytes = 8 * (frame.depth.nbytes + 4096)  # as the simulator's pool: 8 frames
    results: dict[str, list[float]] = {"shm": [], "tcp": [], "shm_first": [], "tcp_first": []}
    for _ in range(max(1, frames // TRANSPORT_BURST)):
        for name, shared in (("shm", True), ("tcp", False)):
            port = free_tcp_port()
            session = open_session(BusConfig(listen=(f"tcp/127.0.0.1:{port}",),
                                             shared_memory=shared))
            queue = context.Queue()
            receiver = context.Process(target=_receive_frames,
                                       args=(port, shared, TRANSPORT_BURST, queue))
            receiver.start()
            try:
                queue.get(timeout=60)  # subscribed
                bus = Bus(session, Keys("nao"), "bench-camera")
                pub = bus.publisher(bus.keys.depth, DepthFrame,
                                    shm_bytes=pool_bytes if shared else 0)
                time.sleep(0.5)  # the subscription reaches the publisher
                next_t = time.monotonic()
                attempts = 4 * (TRANSPORT_BURST + WARM_UP_FRAMES)  # bounded: until the burst is in
                for _ in range(attempts):
                    if not queue.empty() or not receiver.is_alive():
                        break
                    pub.put(frame)
                    next_t += 1.0 / TRANSPORT_RATE_HZ
                    time.sleep(max(0.0, next_t - time.monotonic()))
                received = queue.get(timeout=60)
                results[f"{name}_first"] += received[:WARM_UP_FRAMES]
                results[name] += received[WARM_UP_FRAMES:]
            finally:
                receiver.join(10)
                if receiver.is_alive():
                    receiver.kill()
                session.close()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few frames")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    frames = 10 if args.quick else 60
    gl_frames = 5 if args.quick else 30
    scenario = load_scenario(SCENARIO)
    results: dict[tuple[str, str], tuple[float, float, float]] = {}
    vga_frame: DepthFrame | None = None
    for egl in (True, False):  # the EGL plugin must load before the world is built
        with NaoSim(scenario, rendering=egl) as sim:
            state = sim.read_state()
            pose = LegOdometry.at_start(scenario).update(state.q, state.imu_quaternion,
                                                         state.foot_force)
            loaded = cam.renderer_for(sim.client) == pb.ER_BULLET_HARDWARE_OPENGL
            for name, renderer, threads in RENDERERS:
                if (renderer == "egl") != egl or (renderer == "egl" and not loaded):
                    continue  # EGL needs its own client; the others run in the plain one
                for resolution in ("vga", "qvga"):
                    settings = {} if threads is None else {"threads": threads}
                    camera = cam.XtionCamera(resolution=resolution, seed=0, renderer=renderer,
                                             **settings)
                    n = frames if renderer == "raycast" else gl_frames
                    results[(name, resolution)] = measure(sim.client, pose, camera, n)
                    if vga_frame is None and renderer == "raycast" and resolution == "vga":
                        image = camera.capture(sim.client, pose)
                        k = image.intrinsics
                        vga_frame = DepthFrame(
                            width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy,
                            depth=image.depth_mm, camera_position=np.asarray(pose.position, dtype=float),
                            camera_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                            capture_stamp_ns=time.time_ns())
    print(f"numba threads: {cam.XtionCamera().threads} (raycast, the default), "
          f"{numba.config.NUMBA_NUM_THREADS} (raycast_all_threads)")
    print(f"{'renderer':>19} {'res':>5} {'frame ms':>9} {'render ms':>10} {'cpu ms':>7} "
          f"{'fps':>7}  default")
    figures: dict[str, float] = {}
    for (name, resolution), (total, render, cpu) in results.items():
        default = name == "raycast"
        print(f"{name:>19} {resolution:>5} {total * 1e3:9.2f} {render * 1e3:10.2f} "
              f"{cpu * 1e3:7.2f} {1.0 / total:7.1f}  {'*' if default else ''}")
        prefix = resolution if default else f"{resolution}_{name}"
        figures[f"{prefix}_fps"] = round(1.0 / total, 2)
        figures[f"{prefix}_frame_median_ms"] = round(total * 1e3, 3)
        figures[f"{prefix}_render_median_ms"] = round(render * 1e3, 3)
        figures[f"{prefix}_frame_cpu_median_ms"] = round(cpu * 1e3, 3)
    gl = {"vga": "egl", "qvga": "tiny"}  # what renderer="gl" takes at each size
    for resolution, name in gl.items():
        if (name, resolution) in results:
            figures[f"{resolution}_gl_fps"] = figures[f"{resolution}_{name}_fps"]
            figures[f"{resolution}_speedup_vs_gl"] = round(
                results[(name, resolution)][0] / results[("raycast", resolution)][0], 2)
    if vga_frame is not None:
        latency = transport_latency(vga_frame, 60 if args.quick else 300)
        print(f"\nVGA depth frame to another process, decoded, at {TRANSPORT_RATE_HZ:.0f} Hz")
        print(f"{'transport':>10} {'frames':>7} {'median ms':>10} {'p99 ms':>8} {'max ms':>8}")
        for name in ("shm", "tcp"):
            ms = np.asarray(latency[name])
            first = latency[f"{name}_first"]
            if first:
                figures[f"depth_transport_{name}_first_frame_max_ms"] = round(max(first), 3)
            if not ms.size:
                continue
            print(f"{name:>10} {ms.size:7d} {np.median(ms):10.2f} {np.percentile(ms, 99):8.2f} "
                  f"{ms.max():8.2f}")
            figures[f"depth_transport_{name}_median_ms"] = round(float(np.median(ms)), 3)
            figures[f"depth_transport_{name}_p99_ms"] = round(float(np.percentile(ms, 99)), 3)
            figures[f"depth_transport_{name}_frames"] = int(ms.size)
    figures["load_average"] = round(os.getloadavg()[0], 2)
    figures["niceness"] = os.nice(0)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
