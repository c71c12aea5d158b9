"""Depth rendering in a child process, so the physics loop never waits for a frame.

A frame takes milliseconds (ray cast) to tens of milliseconds (software GL),
pybullet holds the GIL while it works (and its EGL context is bound to one
thread), so frames are rendered in a separate process: it keeps a mirror of
the world (the scenario's terrain, its boxes where they stand now, and a
kinematic copy of NAO, posed each frame as the simulated robot really stands)
and returns noisy Xtion frames. The mirror never steps physics; the ray caster
reads the mirror's collision shapes where its bodies and links are posed.

Frames come back through shared memory (:class:`FrameSlots`), not the pipe:
a VGA frame is 600 KB and a pipe holds 64 KB, so through the pipe each frame
was pickled, written in ten pieces (each a wake-up of the reader on these
shared cores) and unpickled. The child writes the image into one of two
slots of a shared segment and sends only ``(frame_id, slot)``; the parent
reads the slot in place.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
from dataclasses import dataclass
from multiprocessing import shared_memory
from typing import Any

import numpy as np
import pybullet as pb

from protocol.scenario import Scenario
from robot_sim import model
from robot_sim.camera import CameraPose, XtionCamera, forget_client, prepare_rendering, shapes_of
from robot_sim.world import build_world, yaw_quaternion


@dataclass(frozen=True)
class RenderRequest:
    """Where the robot really is at capture time, and where its lens is."""

    frame_id: int
    base_position: np.ndarray  # [m] torso link frame, world
    base_quaternion: np.ndarray  # (x, y, z, w)
    q: np.ndarray  # [rad] joint angles, JOINT_NAMES order
    camera_position: np.ndarray  # [m] optical frame, world
    camera_rotation: np.ndarray  # world from optical frame
    # (patch index, x [m], y [m], yaw [rad]) of every box that has moved (robot_sim.box_motion)
    boxes: tuple[tuple[int, float, float, float], ...] = ()


FRAME_SLOTS = 2  # the frame handed out stays intact while the next one renders


class FrameSlots:
    """Depth images (uint16, ``shape``) in a shared-memory segment of ``slots`` slots.

    The parent creates the segment (``name=None``) and unlinks it on
    :meth:`close`; the child attaches to it by name. Slot ``frame_id % slots``
    holds frame ``frame_id``.
    """

    def __init__(self, shape: tuple[int, int], slots: int = FRAME_SLOTS,
                 name: str | None = None) -> None:
        """Create (``name`` None) or attach to the segment."""
        self.shape = shape
        self.slots = slots
        nbytes = slots * shape[0] * shape[1] * np.dtype(np.uint16).itemsize
        self._owner = name is None
        self._segment = shared_memory.SharedMemory(name=name, create=self._owner, size=nbytes)
        self._images: np.ndarray | None = np.ndarray((slots, *shape), dtype=np.uint16,
                                                     buffer=self._segment.buf)

    @property
    def name(self) -> str:
        """The segment's name (what the child attaches to)."""
        return self._segment.name

    def slot_of(self, frame_id: int) -> int:
        """The slot that holds ``frame_id``."""
        return frame_id % self.slots

    def write(self, frame_id: int, image: np.ndarray) -> int:
        """Copy ``image`` into the slot of ``frame_id``; return the slot."""
        if image.shape != self.shape:
            raise ValueError(f"frame {frame_id} is {image.shape}, slots are {self.shape}")
        assert self._images is not None, "closed"
        slot = self.slot_of(frame_id)
        np.copyto(self._images[slot], image, casting="unsafe")
        return slot

    def image(self, slot: int) -> np.ndarray:
        """The image in ``slot``, read-only, in place (valid until that slot is reused)."""
        assert self._images is not None, "closed"
        view = self._images[slot]
        view.flags.writeable = False
        return view

    def close(self) -> None:
        """Detach; the creator also removes the segment. Closing twice is harmless."""
        if self._images is None:
            return
        self._images = None  # the segment cannot close while an array exports its buffer
        self._segment.close()
        if self._owner:
            try:
                self._segment.unlink()
            except FileNotFoundError:
                pass


class MirrorWorld:
    """The terrain plus a posable NAO in a private client, for rendering only."""

    def __init__(self, scenario: Scenario, camera: XtionCamera) -> None:
        """Connect, prepare rendering (before any body), build terrain and robot."""
        self.camera = camera
        self.client = pb.connect(pb.DIRECT)
        if camera.renderer != "raycast":
            prepare_rendering(self.client, camera.egl_wanted)
        self.scenario = scenario
        self.world = build_world(self.client, scenario)
        self.body = pb.loadURDF(str(model.URDF_PATH), useFixedBase=True,
                                physicsClientId=self.client)
        index = {pb.getJointInfo(self.body, i, physicsClientId=self.client)[1].decode(): i
                 for i in range(pb.getNumJoints(self.body, physicsClientId=self.client))}
        self.joint_ids = [index[name] for name in model.JOINT_NAMES]
        dyn = pb.getDynamicsInfo(self.body, -1, physicsClientId=self.client)
        self._inertial = (dyn[3], dyn[4])
        if camera.renderer == "raycast":
            shapes_of(self.client).world_scene()  # hulls built now, not in the first frame

    def pose_robot(self, request: RenderRequest) -> None:
        """Put the mirror robot where the request says the simulated one stands."""
        pos, quat = pb.multiplyTransforms(request.base_position.tolist(),
                                          request.base_quaternion.tolist(), *self._inertial)
        pb.resetBasePositionAndOrientation(self.body, pos, quat, physicsClientId=self.client)
        for jid, value in zip(self.joint_ids, request.q, strict=True):
            pb.resetJointState(self.body, jid, float(value), physicsClientId=self.client)

    def pose_boxes(self, request: RenderRequest) -> None:
        """Put the boxes that have moved where the request says they stand."""
        for index, x, y, yaw in request.boxes:
            height = self.scenario.patches[index].height
            pb.resetBasePositionAndOrientation(self.world.patches[index], [x, y, height / 2.0],
                                               yaw_quaternion(yaw), physicsClientId=self.client)

    def render(self, request: RenderRequest) -> np.ndarray:
        """Pose the mirror robot and the moved boxes; return the noisy depth image (uint16 mm)."""
        self.pose_robot(request)
        self.pose_boxes(request)
        pose = CameraPose(request.camera_position, request.camera_rotation)
        return self.camera.capture(self.client, pose).depth_mm

    def close(self) -> None:
        """Disconnect."""
        pb.disconnect(physicsClientId=self.client)
        forget_client(self.client)


def _worker_main(conn: multiprocessing.connection.Connection, scenario: Scenario,
                 camera: XtionCamera, slots_name: str) -> None:
    camera.warm_up()  # the camera came pickled: compile or load its kernels before frame 1
    k = camera.intrinsics
    slots = FrameSlots((k.height, k.width), name=slots_name)
    world = MirrorWorld(scenario, camera)
    try:
        conn.send(("ready", None))
        while True:
            request = conn.recv()
            if request is None:
                break
            slot = slots.write(request.frame_id, world.render(request))
            conn.send((request.frame_id, slot))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        world.close()
        slots.close()
    conn.close()
    # nothing is left to flush: skip the interpreter's finalisation (about 1 s with numba
    # loaded), which the daemon's shutdown would otherwise wait for
    os._exit(0)


class RenderWorker:
    """A child process that renders frames on request (one in flight at a time)."""

    def __init__(self, scenario: Scenario, camera: XtionCamera, start_timeout: float = 60.0
                 ) -> None:
        """Start the child and wait until its world is built."""
        context = mp.get_context("spawn")
        k = camera.intrinsics
        self.slots = FrameSlots((k.height, k.width))
        self._conn, child = context.Pipe()
        self.busy = False
        self.process = context.Process(target=_worker_main,
                                       args=(child, scenario, camera, self.slots.name),
                                       name="sim-render", daemon=True)
        self.process.start()
        child.close()
        if not self._conn.poll(start_timeout):
            self.close()
            raise RuntimeError("render worker did not start")
        self._conn.recv()

    def request(self, request: RenderRequest) -> None:
        """Ask for one frame (call only when not busy)."""
        self._conn.send(request)
        self.busy = True

    def poll(self, timeout: float = 0.0) -> tuple[int, np.ndarray] | None:
        """The finished frame (frame_id, depth) if one is ready within ``timeout`` [s].

        ``depth`` (uint16 mm) is read-only and in place in shared memory: it stays
        intact while the next frame renders, and is overwritten by the one after.
        """
        if not self.busy or not self._conn.poll(timeout):
            return None
        result: Any = self._conn.recv()
        self.busy = False
        frame_id, slot = int(result[0]), int(result[1])
        return frame_id, self.slots.image(slot)

    def close(self) -> None:
        """Stop the child (it exits on the sentinel; terminated if it does not)."""
        try:
            self._conn.send(None)
        except (OSError, BrokenPipeError):
            pass
        self.process.join(2.0)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(2.0)
        self._conn.close()
        self.slots.close()
