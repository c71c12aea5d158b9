"""The off-board planning daemon: depth -> elevation map, goal -> RRT footstep plan.

Four threads, so that mapping never blocks planning and neither stalls the bus:

- mapping: fuses the newest DepthFrame (older queued frames are skipped and
  counted: the map wants the freshest view, not a backlog) and publishes the
  fused map at ``mapping.fused_map_rate``;
- visibility clean-up: at ``mapping.visibility_cleanup_rate`` it ray-traces
  a snapshot of the map and clears the cells seen through, off the mapping
  thread;
- planning: answers each Goal query: it takes the current map (or the
  configured map file), fills the safe zone under the robot's feet (from the
  gait daemon's GaitState), plans, publishes the FootstepPlan and the tree,
  waits for the robot's PlanAck and replies with a GoalReply. It then follows
  the walk (``[replan]``): at each landing it replans from the stance a few
  steps ahead when the remaining steps break R1-R3 on the map as it is now, or when the
  plan is a stage towards a goal not yet on the known map
  (:mod:`runtime.planning.exploration`), or (``replan.on_landing``) when the
  landed foot is off its plan by the robot's estimate; the gait joins the new
  plan at a step boundary;
- block watch: at each landing of the walk followed, it cuts the plan before a
  remaining step the map now shows blocked (a box moved into the way), even
  while the planning thread is busy replanning; the planning thread then plans
  on from the cut's end (``planner_walk``).

Depth frames are placed by the robot's own estimate
(:mod:`runtime.daemons.planner_mapping`).

The parts: the configuration (``planner_config``), the map from depth
(``planner_mapping``), following a walk and replanning (``planner_walk``); the
messages of a planning result are ``runtime.planning.plan_message``'s.

The watchdog is fed only while all four threads and the main loop make
progress: each reports every iteration (at most 0.1 s apart while idle) and a
plan runs within its declared budget (``plan_stall_s``); a hung thread stops
the pings and systemd restarts the daemon. SIGTERM stops the daemon within
2 s, a plan in progress included (it is abandoned, its goal answered). Goals
wait in a bounded queue that drops the oldest (answered "superseded",
counted); every refused message is counted in ``rejected_messages``.
"""

from __future__ import annotations

import copy
import threading
import time
import uuid
from typing import Any

import numpy as np

from protocol import (
    Cancel,
    DepthFrame,
    ElevationMap,
    Envelope,
    ExecutionStatus,
    FootstepPlan,
    GaitState,
    Goal,
    GoalReply,
    PlanAck,
    PlannerTree,
    ProtocolError,
    RobotState,
    decode,
    encode,
)
from protocol.mapfile import GridMap, load_map
from protocol.messages import BasePose
from runtime.capability import Capability, load_capability, resolve
from runtime.daemons.counters import SharedCounters
from runtime.daemons.planner_config import PlannerDaemonConfig, ReplanConfig
from runtime.daemons.planner_mapping import CLEANUP_STALL_S, IDLE_BEAT_S, DepthMapping
from runtime.daemons.planner_walk import WALK_LOST_S, WalkFollowing
from runtime.daemons.queues import DropOldestQueue
from runtime.daemons.walk_record import Walk
from runtime.estimation.body_frames import BodyFrames
from runtime.estimation.pose_buffer import PoseBuffer
from runtime.footsteps import FootPose, Stance
from runtime.mapping.mapper import ElevationMapper
from runtime.mapping.motion import MotionUncertainty
from runtime.mapping.safe_zone import apply_safe_zone
from runtime.planning.config import PlannerConfig
from runtime.planning.exploration import DistanceField
from runtime.planning.model import Goal as PlanGoal
from runtime.planning.model import PlanResult
from runtime.planning.plan_message import plan_message, tree_message
from runtime.planning.planner import Planner
from runtime.planning.warmup import JitWatch, compiled_signatures, warm_up_planner

STATUS_MAX_AGE_S = 1.0  # [s] an ExecutionStatus older than this is not the robot's present


def replan_planner_config(planner: PlannerConfig, replan: ReplanConfig,
                          budget: int) -> PlannerConfig:
    """``planner`` with ``budget`` RRT iterations and A* expansions (0: its own).

    With ``replan.lattice_horizon`` the heuristic's tables stop that far past the
    start's cost to go (``astar.lattice_horizon``).
    """
    out = copy.deepcopy(planner)
    if budget > 0:
        out.rrt.i_max = budget
        out.anytime.expansions = budget
    if replan.lattice_horizon > 0.0:
        out.astar.lattice_horizon = replan.lattice_horizon
    return out


class PlannerDaemon(WalkFollowing, DepthMapping):
    """Depth frames and goals in; maps, plans and trees out."""

    def __init__(self, config: PlannerDaemonConfig, *, base_dir: str = "", **kwargs: Any) -> None:
        super().__init__("planner", config.bus, base_dir=base_dir, **kwargs)
        self.config = config
        self.mapper = ElevationMapper(config.mapping)
        self.map_lock = threading.Lock()
        self.file_map: GridMap | None = None
        # what the gait can walk: every plan satisfies it (the gait daemon checks it too)
        self.capability = (load_capability(resolve(config.planner.capability, base_dir))
                           if config.planner.capability else None)
        # the step timing the gait runs and the robot's control tick: plans carry it
        self.timing = (self.capability or Capability()).timing
        if config.map_source == "file":
            import os

            path = config.map_file
            if base_dir and not os.path.isabs(path):
                path = os.path.join(base_dir, path)
            self.file_map = load_map(path)
        self.goals: DropOldestQueue[tuple[Any, Goal]] = DropOldestQueue(config.goal_queue)
        self._awaited_plan = ""  # the plan whose PlanAck the planning thread waits for
        self._ack: PlanAck | None = None
        self.ack_event = threading.Condition()
        # updated from the mapping, clean-up and planning threads and the Zenoh callbacks
        self.stats = SharedCounters(("frames_fused", "frames_dropped", "frames_skipped",
                                     "cells_cleared", "plans", "plans_failed", "goals_refused",
                                     "goals_superseded", "plans_capped", "jit_after_ready",
                                     "acks_unexpected", "frames_unposed", "poses_refused",
                                     "replans", "replans_failed", "replans_refused",
                                     "replan_latency_ms_max", "stages", "cuts", "stops"))
        self._threads: list[threading.Thread] = []
        self._frames_seen = 0
        self.newest_fused = (0.0, 0.0)  # [s, monotonic] the newest fused frame arrived, fused
        self.jit_watch: JitWatch | None = None  # set by warm_up
        # the robot's recent poses and joint angles on its clock (tf2's buffer)
        self.poses = PoseBuffer(config.pose_history_s)
        self.pose_lock = threading.Condition()
        self.body = BodyFrames()
        self.motion = MotionUncertainty()
        self._walk: Walk | None = None  # the walk the planning thread follows after a goal
        self._send_lock = threading.Lock()  # plans to the gait: planning thread, block watch
        self._field: DistanceField | None = None  # the last staging decision's way to the goal
        # plans to staging points: short, with a small budget (they must fail fast)
        self._staging_config = replan_planner_config(config.planner, config.replan,
                                                     config.replan.staging_budget)
        # plans to staging points from where the robot stands: the full budget
        self._standing_config = replan_planner_config(config.planner, config.replan, 0)
        # replans while walking: a counted budget that fits in the lead steps
        self._replan_config = replan_planner_config(config.planner, config.replan,
                                                    config.replan.budget)

    # --- bus -------------------------------------------------------------
    def warm_up(self) -> None:
        """Compile every kernel the daemon uses (mapping and planning) before READY.

        The mapping path runs on a synthetic depth frame that went through the
        wire codec (decoded arrays are read-only: another numba signature than
        a fresh array), including the visibility clean-up and the safe zone;
        the planning path runs every algorithm, replanning and plan checks on
        maps from a file and from that depth frame (``warm_up_planner``). A fresh
        install compiles here (numba caches the machine code on disk, so later
        starts load it); after this, :attr:`jit_watch` reports anything that
        still specialises, which would cost its compile time inside a plan.
        """
        started = time.monotonic()
        depth_grid = self._warm_up_mapping()
        plans = warm_up_planner(self.config.planner, [depth_grid], self.capability)
        self.jit_watch = JitWatch()
        self.log.info("kernels ready in %.1f s (%d warm-up plans, %d kernel signatures)",
                      time.monotonic() - started, plans, len(compiled_signatures()))

    def setup_bus(self) -> None:
        """Warm up, then declare publishers, the goal queryable and the subscriptions."""
        self.warm_up()
        b = self.b
        self.map_pub = b.publisher(self.keys.map, ElevationMap)
        self.plan_pub = b.publisher(self.keys.plan, FootstepPlan)
        self.tree_pub = b.publisher(self.keys.planner_tree, PlannerTree)
        # a walk into a step the map shows blocked whose cut came too late is cancelled
        self.cancel_pub = b.publisher(self.keys.cancel, Cancel)
        self.depth = b.latest(self.keys.depth, DepthFrame)
        self.gait_state = b.latest(self.keys.gait_state, GaitState)
        self.status = b.latest(self.keys.execution_status, ExecutionStatus)
        if self.config.camera_pose == "base_pose":
            b.subscribe(self.keys.base_pose, BasePose, self._on_base_pose)
            b.subscribe(self.keys.robot_state, RobotState, self._on_robot_state)
        b.subscribe(self.keys.plan_ack, PlanAck, self._on_ack)
        self.queryable = self.session.declare_queryable(self.keys.goal, self._on_goal_query)
        for name, target in (("mapping", self._mapping_loop), ("cleanup", self._cleanup_loop),
                             ("planning", self._planning_loop),
                             ("blockwatch", self._watch_loop)):
            self.watch(name)  # the watchdog is fed only while this thread makes progress
            thread = threading.Thread(target=self._guard(name, target), name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def teardown_bus(self) -> None:
        """Stop taking goals, answer the queued ones, join the workers within the stop budget.

        A plan still running when the budget is spent is abandoned (the threads are
        daemon threads: the process exits without them).
        """
        try:
            self.queryable.undeclare()
        except Exception:
            self.log.debug("goal queryable already gone")
        for query, goal in self.goals.drain():
            self._reply(query, GoalReply(goal_id=goal.goal_id, accepted=False,
                                         reason="the planner is stopping"))
        with self.ack_event:
            self.ack_event.notify_all()  # an ack wait ends at once
        for thread in self._threads:
            thread.join(self.stop_time_left())
            if thread.is_alive():
                self.log.warning("%s thread still busy at shutdown: abandoned", thread.name)
                self.abandon(f"the {thread.name} thread")

    def check_jit(self, where: str) -> None:
        """Count and log kernel specialisations that appeared since the last check.

        Nothing should specialise after READY (the warm-up covers every path):
        one that does cost its compile or cache-load time inside ``where``.
        """
        if self.jit_watch is None:
            return
        new = self.jit_watch.new()
        if new:
            self.jit_watch.mark()
            self.stats.add("jit_after_ready", len(new))
            self.log.warning("%s: %d kernel specialisations after READY (the warm-up missed "
                             "them): %s", where, len(new), "; ".join(new)[:500])

    def _guard(self, name: str, loop: Any) -> Any:
        def run() -> None:
            try:
                loop()
                self.unwatch(name)  # ended on purpose (stop, or nothing to do)
            except Exception:
                self.log.exception("%s thread failed: stopping the daemon", name)
                self.request_stop("worker thread failed")
        return run

    def counters(self) -> dict[str, int]:
        """Bus counters plus mapping and planning figures."""
        out = super().counters()
        out.update(self.stats.snapshot())
        return out

    def _on_ack(self, _envelope: Envelope, ack: PlanAck) -> None:
        with self.ack_event:
            if not self._awaited_plan or ack.plan_id != self._awaited_plan:
                # an ack for no plan of ours (or one given up on): kept, it would pile up
                self.stats.add("acks_unexpected")
                self.reject("unexpected_ack")
                return
            self._ack = ack
            self.ack_event.notify_all()

    def _on_goal_query(self, query: Any) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            goal = decode(payload)
            if not isinstance(goal, Goal):
                raise ProtocolError(f"expected a Goal, got {type(goal).__name__}", field="type")
        except ProtocolError as exc:
            self.stats.add("goals_refused")
            self.reject("bad_goal")
            self._reply(query, GoalReply(accepted=False, reason=f"bad goal: {exc}"))
            return
        except Exception as exc:  # a query without a usable payload: answered, never raised
            self.stats.add("goals_refused")
            self.reject("bad_goal")
            self._reply(query, GoalReply(accepted=False, reason=f"bad goal query: {exc}"[:300]))
            return
        if self.stop_event.is_set():
            self._reply(query, GoalReply(goal_id=goal.goal_id, accepted=False,
                                         reason="the planner is stopping"))
            return
        evicted = self.goals.put((query, goal))
        if evicted is not None:  # the newest goal is what the user wants now
            self.stats.add("goals_superseded")
            old_query, old_goal = evicted
            self._reply(old_query, GoalReply(goal_id=old_goal.goal_id, accepted=False,
                                             reason="superseded: newer goals queued"))

    def _reply(self, query: Any, reply: GoalReply) -> None:
        try:
            query.reply(query.key_expr, encode(reply, sender=self.name))
        except Exception:
            self.log.exception("could not reply to a goal query")
        finally:
            query.drop()

    # --- planning --------------------------------------------------------
    def _planning_loop(self) -> None:
        while not self.stop_event.is_set():
            self.alive("planning")
            item = self.goals.get(timeout=IDLE_BEAT_S)
            if item is None:
                continue
            query, goal = item
            self._walk = None
            try:
                reply = self.handle_goal(goal)
            except Exception as exc:
                self.log.exception("planning failed")
                reply = GoalReply(goal_id=goal.goal_id, accepted=False,
                                  reason=f"planner error: {exc}")
            self._reply(query, reply)
            walk, self._walk = self._walk, None
            if reply.accepted and walk is not None and self.config.replan.enabled:
                try:
                    self.follow(walk)
                except Exception:
                    self.log.exception("goal %s: following the walk failed", walk.goal_id)

    def _wait_for_gait_state(self) -> GaitState | None:
        """The robot's GaitState if one is recent, waiting ``gait_state_wait_s`` for it.

        A state from before a cut link or a restart says where the feet were, not where
        they are: planned from it, the plan's start would be refused by the robot.
        """
        deadline = time.monotonic() + self.config.gait_state_wait_s
        while not self.stop_event.is_set():
            gait = self.gait_state.get()
            fresh = time.monotonic() - self.gait_state.received_at <= \
                self.config.gait_state_max_age_s
            if gait is not None and fresh:
                return gait
            if time.monotonic() >= deadline:
                break
            self.alive("planning")
            self.stop_event.wait(0.02)
        return None

    def _wait_for_map(self) -> str:
        if self.file_map is not None:
            return ""
        deadline = time.monotonic() + self.config.frames_timeout_s
        while self.stats["frames_fused"] < self.config.min_frames:
            if time.monotonic() > deadline or self.stop_event.is_set():
                return (f"only {self.stats['frames_fused']} depth frames fused "
                        f"(need {self.config.min_frames})")
            self.alive("planning")
            self.stop_event.wait(0.05)
        return ""

    def handle_goal(self, goal: Goal) -> GoalReply:
        """Plan to ``goal`` from where the robot stands, send the plan, await the ack."""
        goal_id = goal.goal_id or uuid.uuid4().hex[:12]
        gait = self._wait_for_gait_state()
        if gait is None:
            return GoalReply(goal_id=goal_id, accepted=False,
                             reason="no recent GaitState: where the robot stands is unknown")
        status = self.status.get()
        # the gait sends its status at >= 2 Hz: one older than a second predates a cut link
        # or a restart and says nothing about now
        if status is not None and str(status.state) == "executing" and \
                time.monotonic() - self.status.received_at <= STATUS_MAX_AGE_S:
            return GoalReply(goal_id=goal_id, accepted=False, reason="busy: a plan is executing")
        problem = self._wait_for_map()
        if problem:
            return GoalReply(goal_id=goal_id, accepted=False, reason=problem)
        grid = self.planning_map()
        assert grid is not None
        left, right = np.asarray(gait.left_foot), np.asarray(gait.right_foot)
        if self.file_map is None:  # a map file is complete; a camera never sees under the feet
            grid = apply_safe_zone(grid, left.tolist(), right.tolist(),
                                   self.config.mapping.safe_zone)
        exploring = self.exploring
        if not grid.contains(goal.x, goal.y) and not exploring:
            return GoalReply(goal_id=goal_id, accepted=False,
                             reason=f"goal ({goal.x:.2f}, {goal.y:.2f}) is off the map")
        planner = Planner(grid, self.config.planner, self.capability)
        start = Stance(left=FootPose(*map(float, left)), right=FootPose(*map(float, right)),
                       support=self.config.planner.rrt.first_support)
        target = PlanGoal(goal.x, goal.y, goal.radius)
        with self.busy("planning", self.config.plan_stall_s, cpu=True):
            result, staged = self._plan_towards(planner, grid, start, target, None)
        self.check_jit(f"goal {goal_id}")
        if result.stats.capped:
            self.stats.add("plans_capped")
            self.log.warning("goal %s: the %.1f s CPU-time cap cut the search after %d "
                             "iterations (the plan depends on this machine's speed)", goal_id,
                             self.config.planner.anytime.time_cap, result.stats.iterations)
        plan_id = uuid.uuid4().hex[:12] if result.ok else ""
        self.tree_pub.put(tree_message(result, plan_id, goal_id))
        if not result.ok:
            self.stats.add("plans_failed")
            return GoalReply(goal_id=goal_id, accepted=False, reason=result.reason or "failed",
                             tree_size=result.stats.tree_size,
                             iterations=result.stats.iterations,
                             planning_time_ms=result.stats.time_ms)
        self.stats.add("plans")
        plan = plan_message(result, self.config.planner.foot, plan_id=plan_id,
                            goal_id=goal_id, timing=self.timing)
        self.log.info("plan %s: %d steps, tree %d, %.0f ms", plan_id, len(plan.footsteps),
                      result.stats.tree_size, result.stats.time_ms)
        ack = self._send(plan)
        accepted = ack is not None and ack.accepted
        reason = "" if accepted else (ack.reason if ack is not None
                                      else "the robot did not acknowledge the plan")
        if accepted:
            self._walk = Walk(goal_id=goal_id, goal=target, result=result, plan_id=plan_id,
                              staged=staged)
        return GoalReply(goal_id=goal_id, accepted=accepted, reason=reason, plan_id=plan_id,
                         steps=len(plan.footsteps), tree_size=result.stats.tree_size,
                         iterations=result.stats.iterations,
                         planning_time_ms=result.stats.time_ms)

    def _send(self, plan: FootstepPlan) -> PlanAck | None:
        """Publish ``plan`` and wait for the robot's PlanAck (None: none came)."""
        with self.ack_event:  # armed before the plan goes out: its ack may come at once
            self._awaited_plan, self._ack = plan.plan_id, None
        self.plan_pub.put(plan)
        return self._await_ack(plan.plan_id)

    def _message(self, result: PlanResult, goal_id: str) -> FootstepPlan:
        """A plan result as the FootstepPlan message the gait executes."""
        return plan_message(result, self.config.planner.foot, plan_id=uuid.uuid4().hex[:12],
                            goal_id=goal_id, timing=self.timing)

    def _await_ack(self, plan_id: str) -> PlanAck | None:
        """The robot's PlanAck for ``plan_id``; None after ``ack_timeout_s`` or on stop."""
        deadline = time.monotonic() + self.config.ack_timeout_s
        with self.ack_event:
            try:
                while self._ack is None or self._ack.plan_id != plan_id:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0 or self.stop_event.is_set():
                        return None
                    self.ack_event.wait(min(remaining, IDLE_BEAT_S))
                    self.alive("planning")
                return self._ack
            finally:
                self._awaited_plan, self._ack = "", None

__all__ = ["CLEANUP_STALL_S", "IDLE_BEAT_S", "WALK_LOST_S", "PlannerDaemon",
           "PlannerDaemonConfig", "ReplanConfig", "Walk", "replan_planner_config"]
