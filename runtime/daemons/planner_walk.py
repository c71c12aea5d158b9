"""The planner daemon following a walk: replanning from a stance ahead, staging towards a goal.

After a goal is accepted the planning thread follows the walk (``[replan]``): at
each landing it replans from the stance a few steps ahead when the remaining
steps break R1-R3 on the map as it is now, or when the plan is a stage towards a
goal not yet on the known map (:mod:`runtime.planning.exploration`), or
(``replan.on_landing``) when the landed foot is off its plan by the robot's
estimate; the gait joins the new plan at a step boundary.

A remaining step that the map now shows blocked (an obstacle under its sole or
in its swing, beyond what map noise explains: :mod:`runtime.daemons.walk_blocking`) is never
walked: the plan is cut before it at once (a replan that ends at the stance
before it, joined like any other at a step boundary, so the gait stops there
as at any plan's end), and the walk goes on in stages from there: replanned
while the robot walks the cut plan, or from where it stands when none came in
time. Only when the cut itself comes too late is the gait sent a Cancel.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from protocol import Cancel, FootstepPlan, GaitState, PlanAck
from protocol.mapfile import GridMap
from runtime.capability import Capability
from runtime.daemons.base import BusDaemon
from runtime.daemons.counters import SharedCounters
from runtime.daemons.planner_config import PlannerDaemonConfig
from runtime.daemons.replan_timing import ReplanTiming
from runtime.daemons.walk_blocking import (
    BLOCK_SLACK_M,
    CUT_AHEAD_STEPS,
    CUT_BODY_MARGIN_M,
    STOP_LEAD_STEPS,
    WATCH_MARGIN_M,
    blocking_config,
)
from runtime.daemons.walk_record import Walk
from runtime.estimation.body_frames import BodyFrames, Placement, in_world, quaternion_matrix
from runtime.estimation.pose_buffer import ExtrapolationError, PoseBuffer
from runtime.footsteps import FootPose, Stance
from runtime.mapping.safe_zone import apply_safe_zone
from runtime.planning.config import PlannerConfig
from runtime.planning.exploration import DistanceField, distance_to_goal, staging_point
from runtime.planning.model import Goal as PlanGoal
from runtime.planning.model import PlanResult
from runtime.planning.plan_message import tree_message
from runtime.planning.planner import Planner

WALK_LOST_S = 10.0  # [s] no ExecutionStatus this long (the gait sends >= 5 Hz): walk lost


class WalkFollowing(BusDaemon):
    """The planner daemon's following of a walk (a part of ``PlannerDaemon``)."""

    # the daemon's state this part reads and sets (runtime.daemons.planner.PlannerDaemon)
    config: PlannerDaemonConfig
    stats: SharedCounters
    capability: Capability | None
    file_map: GridMap | None
    goals: Any  # DropOldestQueue of (query, Goal)
    status: Any  # Latest[ExecutionStatus]
    gait_state: Any  # Latest[GaitState]
    tree_pub: Any  # TypedPublisher[PlannerTree]
    cancel_pub: Any  # TypedPublisher[Cancel]
    poses: PoseBuffer
    pose_lock: threading.Condition
    body: BodyFrames
    _field: DistanceField | None  # the last staging decision's way to the goal
    _staging_config: PlannerConfig  # plans to staging points: a small budget
    _replan_config: PlannerConfig  # replans while walking: a counted budget, no lattice
    _standing_config: PlannerConfig  # plans to staging points from a standing robot
    _decided_on: GridMap | None = None  # the planning map the last replan was decided on
    _following: Walk | None = None  # the walk the planning thread follows (the block watch's)
    _send_lock: threading.Lock  # one plan offered to the gait at a time (planning, block watch)
    planning_map: Callable[[], GridMap | None]
    window_map: Callable[[float, float, float, float], GridMap | None]
    _send: Callable[[FootstepPlan], PlanAck | None]
    _message: Callable[[PlanResult, str], FootstepPlan]
    _wait_for_gait_state: Callable[[], GaitState | None]
    newest_fused: tuple[float, float]  # [s, monotonic] the newest fused frame arrived, fused

    def _plan_towards(self, planner: Planner, grid: GridMap, start: Stance, goal: PlanGoal,
                      previous: tuple[PlanResult, int] | None,
                      timing: ReplanTiming | None = None,
                      stager: PlannerConfig | None = None) -> tuple[PlanResult, bool]:
        """A plan to ``goal``, or (exploring) to the staging point nearest to it; staged?

        ``previous`` (plan, steps done) replans from that plan's stance, keeping the
        part of its tree that still holds (``Planner.replan``). ``timing`` gets the
        phases' times (field, checker, tables, search). ``stager``: the configuration
        of plans to staging points (default the small staging budget: the robot
        walks on meanwhile).
        """
        timing = timing if timing is not None else ReplanTiming()
        started = time.monotonic()
        try:
            return self._plan_towards_timed(planner, grid, start, goal, previous, timing,
                                            stager or self._staging_config)
        finally:
            # what is not the field, the stager's checker or the tables is the search
            spent = 1e3 * (time.monotonic() - started)
            timing.add("search", spent - sum(timing.phases.get(k, 0.0) for k in
                                             ("field", "stager", "tables")))

    def _plan_towards_timed(self, planner: Planner, grid: GridMap, start: Stance,
                            goal: PlanGoal, previous: tuple[PlanResult, int] | None,
                            timing: ReplanTiming, staging: PlannerConfig
                            ) -> tuple[PlanResult, bool]:
        seed = self.config.seed
        tables0 = planner.tables_ms
        if np.isfinite(grid.height_at(goal.x, goal.y)):
            if previous is not None:
                result = planner.replan(previous[0], previous[1], goal, seed=seed)
            else:
                result = planner.plan(start, goal, seed=seed)
            timing.add("tables", planner.tables_ms - tables0)
            if result.ok or not self.exploring:
                return result, False
        elif not self.exploring:
            result = planner.plan(start, goal, seed=seed)
            timing.add("tables", planner.tables_ms - tables0)
            return result, False
        mx, my = start.midpoint
        t0 = time.monotonic()
        field = distance_to_goal(grid, goal.x, goal.y, self.config.planner.feasibility.dz_max)
        self._field = field  # the staging decision's field, for _progresses
        t0 = timing.since("field", t0)
        stager = Planner(grid, staging, self.capability)
        timing.since("stager", t0)
        tried: PlanResult | None = None
        # a staging point where the robot stands already is no stage (a plan of no steps)
        excluded: list[tuple[float, float]] = [(float(mx), float(my))]
        for _ in range(self.config.replan.staging_candidates):
            point = staging_point(field, mx, my, self.config.replan.staging_reach,
                                  excluded=excluded)
            if point is None:
                break
            tables0 = stager.tables_ms
            tried = stager.plan(start, PlanGoal(point[0], point[1], 0.10), seed=seed)
            timing.add("tables", stager.tables_ms - tables0)
            self.log.info("goal (%.2f, %.2f) not reachable on the known map: staging at "
                          "(%.2f, %.2f), %.2f m left from there: %s", goal.x, goal.y,
                          point[0], point[1], field.at(*point),
                          "planned" if tried.ok else "no plan")
            if tried.ok:
                self.stats.add("stages")
                return tried, True
            excluded.append(point)
        if tried is None:
            tried = planner.plan(start, goal, seed=seed)  # fails: the reason says why
        return tried, False

    @property
    def exploring(self) -> bool:
        """Goals beyond the known map are walked to in stages.

        Only on a map from depth: a map file is the whole world.
        """
        return (self.config.replan.enabled and self.config.replan.explore
                and self.file_map is None)

    def estimated_feet(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Where the robot's soles are now by its own estimate, (x, y, z, yaw) each."""
        with self.pose_lock:
            newest = self.poses.newest_pose_s
            try:
                pose = self.poses.lookup(newest)
            except ExtrapolationError:
                return None
        torso = Placement(pose.position, quaternion_matrix(pose.quaternion))
        frames = self.body.torso_frames(pose.joints)
        return (in_world(torso, frames["left"]).xyz_yaw(),
                in_world(torso, frames["right"]).xyz_yaw())

    def follow(self, walk: Walk) -> None:
        """Follow the walk to its end, replanning from a stance ahead when it is called for.

        At each landing (the gait's first double support after a step): with
        ``replan.on_landing``, when the landed foot is more than
        ``replan.landing_tolerance`` from its plan (by the robot's estimate); when
        the remaining steps break R1-R3 or the capability on
        the map as it is now, or when the plan walked is a staging plan, a plan from
        the stance ``replan.lead_steps`` steps ahead is made, sent and (if the gait
        switches to it) followed instead. A new goal ends the following.
        """
        self._following = walk  # the block watch checks its landings from now on
        try:
            self._follow(walk)
        finally:
            self._following = None

    def _follow(self, walk: Walk) -> None:
        config = self.config.replan
        seen = -1
        replans = 0
        while not self.stop_event.is_set() and len(self.goals) == 0:
            self.alive("planning")
            self.stop_event.wait(0.02)
            if walk.cut and replans < config.max_replans:  # the block watch cut the walk
                walk.cut = False
                replans += 1
                self._plan_on_from_cut(walk)
                seen = -1
                continue
            status, gait = self.status.get(), self.gait_state.get()
            if status is None or gait is None:
                continue
            if time.monotonic() - self.status.received_at > WALK_LOST_S:
                self.log.warning("goal %s: no ExecutionStatus for %.0f s: no longer following "
                                 "the walk", walk.goal_id, WALK_LOST_S)
                return
            if status.plan_id in walk.plan_ids and str(status.state) != "executing" and \
                    self.status.received_at > walk.switched_at:
                if str(status.state) == "done" and walk.staged and replans < config.max_replans:
                    replans += 1
                    if not self._next_stage(walk):
                        return
                    seen = -1
                    continue
                return
            if gait.plan_id != walk.plan_id or gait.step_index < 0:
                continue  # the switch shows once the new plan's first step lifts
            if str(gait.support) != "double" or gait.step_index <= seen:
                continue
            seen = gait.step_index
            if replans >= config.max_replans:
                continue
            arrived, fused = self.newest_fused  # the newest frame in the map checked now
            checked = time.monotonic()
            timing = ReplanTiming()
            if fused > 0.0:  # a map from depth (a map file has no frames)
                timing.add("fuse", 1e3 * (fused - arrived))
                checked = timing.since("wait", fused)
            landed = gait.step_index
            # the walk as at this landing (the block watch may cut it meanwhile)
            view = dataclasses.replace(walk)
            if view.plan_id != gait.plan_id:
                continue
            reason, shift = self._replan_reason(view, landed)
            timing.since("check", checked)
            if reason:
                replans += 1
                if self._replan(walk, landed, reason, shift, timing):
                    seen = -1

    def _replan_reason(self, walk: Walk, landed: int) -> tuple[str, np.ndarray | None]:
        """Why the walk needs a new plan after step ``landed`` ('' when it does not)."""
        steps = walk.result.footsteps
        step = steps[landed]
        self._decided_on = None  # only a map this check decides on is planned on
        feet = self.estimated_feet() if self.config.replan.on_landing else None
        if feet is not None:
            got = feet[0] if step.side == "left" else feet[1]
            offset = got[:2] - np.array([step.x, step.y])
            if float(np.linalg.norm(offset)) > self.config.replan.landing_tolerance:
                return (f"step {landed} landed {1e3 * float(np.linalg.norm(offset)):.0f} mm "
                        "from its plan"), offset
        if walk.staged:
            return "staging plan: the map has grown", None
        keep = min(landed + self.config.replan.lead_steps, len(steps))
        grid = self.planning_map()
        if grid is None or keep >= len(steps):
            return "", None
        planner = Planner(grid, self.config.planner, self.capability)
        broken = planner.check_footsteps(walk.result.stance_after(keep), steps[keep:])
        if broken >= 0:
            self._decided_on = grid  # the replan plans on the map it was decided on
            return f"step {keep + broken} breaks R1-R3 on the new map", None
        return "", None

    def blocked_step(self, walk: Walk, landed: int, grid: GridMap) -> int:
        """The first step after ``landed`` that ``grid`` shows blocked, or -1.

        Blocked: R1-R3 broken by more than map noise (:func:`blocking_config`) by
        what the camera saw (unknown cells block nothing): that step must not be
        walked, replanned or not.
        """
        steps = walk.result.footsteps
        if landed + 1 >= len(steps):
            return -1
        blocked = Planner(grid, blocking_config(self.config.planner)).check_footsteps(
            walk.result.stance_after(landed + 1), steps[landed + 1:],
            z_tolerance=BLOCK_SLACK_M, unknown_breaks=False)
        return landed + 1 + blocked if blocked >= 0 else -1

    def _map_around(self, result: PlanResult, landed: int) -> GridMap | None:
        """The planning map around the steps of ``result`` after ``landed`` (the watch's)."""
        stance = result.stance_after(landed + 1)
        xy = np.array([[stance.left.x, stance.left.y], [stance.right.x, stance.right.y]]
                      + [[step.x, step.y] for step in result.footsteps[landed + 1:]])
        lo, hi = xy.min(axis=0) - WATCH_MARGIN_M, xy.max(axis=0) + WATCH_MARGIN_M
        return self.window_map(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))

    def _watch_loop(self) -> None:
        """The block watch thread: cut the walk followed before a step shown blocked.

        At each landing of the walk, on the map as it is then: the planning thread
        may be busy with a replan of several seconds meanwhile (a plan it then
        offers for the walk before the cut is dropped, ``_offer``).
        """
        seen: tuple[str, int] = ("", -1)
        while not self.stop_event.is_set():
            self.alive("blockwatch")
            self.stop_event.wait(0.02)
            walk, gait = self._following, self.gait_state.get()
            if walk is None or gait is None or gait.plan_id != walk.plan_id or \
                    gait.step_index < 0 or str(gait.support) != "double":
                continue
            landed = (walk.plan_id, int(gait.step_index))
            if landed[0] == seen[0] and landed[1] <= seen[1]:
                continue
            seen = landed
            with self.busy("blockwatch", self.config.plan_stall_s, cpu=True), self._send_lock:
                if walk.plan_id != landed[0]:
                    continue
                grid = self._map_around(walk.result, landed[1])
                if grid is None:
                    continue
                blocked = self.blocked_step(walk, landed[1], grid)
                now = self.gait_state.get()  # the robot walked on while the map was checked
                if now is not None and now.plan_id == landed[0]:
                    landed = (landed[0], max(landed[1], int(now.step_index)))
                if blocked >= 0 and self._cut(walk, landed[1], blocked, grid):
                    walk.cut = True  # the planning thread plans on from the cut's end

    def _cut(self, walk: Walk, landed: int, blocked: int, grid: GridMap | None = None) -> bool:
        """End the walk's plan before its step ``blocked``; True if the gait took the cut.

        The cut joins :data:`CUT_AHEAD_STEPS` after step ``landed`` (or at ``blocked``
        if nearer) and keeps the steps up to ``blocked``, and (on ``grid``) only those
        whose stance keeps :data:`CUT_BODY_MARGIN_M` more body clearance (the map of
        what blocked them grows as the robot comes nearer: the cut's last stance must
        not be blocked in turn): the gait stops there as at any plan's end, and the
        walk goes on in stages. A cut refused (too late) while a stop can still come
        before the blocked step (:data:`STOP_LEAD_STEPS`) leaves a Cancel (the gait
        stops after the step under way, or the fewest after it it can stop on).
        """
        result = walk.result
        join = min(blocked, landed + CUT_AHEAD_STEPS)
        end = blocked
        if grid is not None and join < blocked:
            margin = Planner(grid, blocking_config(self.config.planner,
                                                   body_margin=CUT_BODY_MARGIN_M))
            closer = margin.check_footsteps(result.stance_after(join),
                                            result.footsteps[join:blocked],
                                            z_tolerance=BLOCK_SLACK_M, unknown_breaks=False)
            end = join + closer if closer >= 0 else blocked
        cut = dataclasses.replace(result, start=result.stance_after(join),
                                  footsteps=result.footsteps[join:end],
                                  vertices=result.vertices[join:end + 1])
        plan = self._message(cut, walk.goal_id)
        ack = self._send(plan)
        if ack is not None and ack.accepted:
            self.stats.add("cuts")
            self.log.info("goal %s: step %d of plan %s is blocked on the new map: cut to %s, "
                          "%d steps from step %d (the walk goes on in stages)", walk.goal_id,
                          blocked, walk.plan_id, plan.plan_id, len(plan.footsteps), join)
            walk.switch(cut, plan.plan_id, True)
            return True
        why = ack.reason if ack is not None else "no answer"
        if blocked - landed < STOP_LEAD_STEPS:
            self.log.warning("goal %s: step %d of plan %s is blocked on the new map and the "
                             "cut was refused (%s): too near to stop before it", walk.goal_id,
                             blocked, walk.plan_id, why)
            return False
        self.stats.add("stops")
        self.log.warning("goal %s: step %d of plan %s is blocked on the new map and the cut "
                         "was refused (%s): cancelling", walk.goal_id, blocked, walk.plan_id,
                         why)
        self.cancel_pub.put(Cancel(plan_id=walk.plan_id,
                                   reason=f"step {blocked} is blocked on the map"))
        return False

    def _plan_on_from_cut(self, walk: Walk) -> bool:
        """Plan on from where the cut walk stops (the full budget) and send it; True if taken.

        The way round what blocked the walk is long: a replan within the walking
        budget rarely finds it, and the robot stops within a few steps anyway. The
        plan starts at the cut plan's end; the gait joins it there if its last step has
        not lifted yet, or starts it once the robot stands there.
        """
        planned_from, cut = walk.plan_id, walk.result  # (the block watch may cut it again)
        end = cut.stance_after(len(cut.footsteps))
        grid = self.planning_map()
        if grid is None:
            return False
        planned = self._plan_standing(walk, self._with_feet(grid, end), end, "the cut walk's end")
        if planned is None:
            return False
        result, staged = planned
        plan, ack = self._offer(walk, planned_from, result, staged)
        if ack is not None and not ack.accepted and ack.reason.startswith("busy"):
            # its last step lifted meanwhile: the robot stands at the cut's end soon
            deadline = time.monotonic() + WALK_LOST_S
            while time.monotonic() < deadline and not self.stop_event.is_set():
                self.alive("planning")
                status = self.status.get()
                if status is not None and str(status.state) != "executing" and \
                        self.status.received_at > walk.switched_at:
                    break
                self.stop_event.wait(0.02)
            plan, ack = self._offer(walk, planned_from, result, staged)
        if plan is None or ack is None or not ack.accepted:
            self.log.info("goal %s: the plan on from the cut walk's end was not taken: %s",
                          walk.goal_id, _refusal(plan, ack))
            return False
        self.stats.add("replans")
        self.log.info("goal %s: plan %s on from the cut walk's end: %d steps%s", walk.goal_id,
                      plan.plan_id, len(plan.footsteps), " (staged)" if staged else "")
        return True

    def _offer(self, walk: Walk, planned_from: str, result: PlanResult, staged: bool,
               timing: ReplanTiming | None = None
               ) -> tuple[FootstepPlan | None, PlanAck | None]:
        """Send ``result`` to the gait unless the walk changed since it was planned.

        The block watch may cut the walk while a plan is made: a plan made for the
        walk before the cut may lead into what it was cut for, and is dropped (no
        plan returned). The gait's ack; the walk goes on with the plan if taken.
        ``timing`` gets the ``message`` and ``ack`` phases.
        """
        timing = timing if timing is not None else ReplanTiming()
        with self._send_lock:
            if walk.plan_id != planned_from:
                return None, None
            t0 = time.monotonic()
            plan = self._message(result, walk.goal_id)
            self.tree_pub.put(tree_message(result, plan.plan_id, walk.goal_id))
            t0 = timing.since("message", t0)
            ack = self._send(plan)
            timing.since("ack", t0)
            if ack is not None and ack.accepted:
                walk.switch(result, plan.plan_id, staged)
            return plan, ack

    def _with_feet(self, grid: GridMap, start: Stance) -> GridMap:
        """``grid`` with the soles of ``start`` (and 2 cm around them) at their height.

        The feet will stand there: whatever the map shows within a sole (and the
        edges of the robot's own feet, seen as it walked) is the foot.
        """
        zone = self.config.mapping.safe_zone
        soles = dataclasses.replace(zone, sole_length=zone.sole_length + 0.04,
                                    sole_width=zone.sole_width + 0.04, behind=0.0,
                                    ahead=0.0, side=0.0)
        return apply_safe_zone(grid, start.left.as_array().tolist(),
                               start.right.as_array().tolist(), soles)

    def _replan(self, followed: Walk, landed: int, reason: str, shift: np.ndarray | None,
                timing: ReplanTiming | None = None) -> bool:
        """Plan from the stance ``lead_steps`` after ``landed``, send it; True if switched.

        Planned on the walk as it is now: the block watch may cut ``followed``
        meanwhile (the plan is then dropped, ``_offer``).
        """
        walk = dataclasses.replace(followed)  # this replan's view of the walk
        timing = timing if timing is not None else ReplanTiming()
        t0 = time.monotonic()
        planned_from = walk.plan_id
        keep = min(landed + self.config.replan.lead_steps, len(walk.result.footsteps))
        # the map the trigger decided on (a snapshot less), else the planning map now
        grid, self._decided_on = self._decided_on or self.planning_map(), None
        gait = self.gait_state.get()
        if grid is None or gait is None:
            return False
        t0 = timing.since("map", t0)
        grid = apply_safe_zone(grid, list(map(float, gait.left_foot)),
                               list(map(float, gait.right_foot)), self.config.mapping.safe_zone)
        start = walk.result.stance_after(keep)
        grid = self._with_feet(grid, start)  # the feet will stand there
        t0 = timing.since("zone", t0)
        planner = Planner(grid, self._replan_config, self.capability)
        timing.since("checker", t0)
        previous: tuple[PlanResult, int] | None = (walk.result, keep)
        if shift is not None:  # where the feet will be by the estimate, not by the plan
            dx, dy = float(shift[0]), float(shift[1])
            start = Stance(left=FootPose(start.left.x + dx, start.left.y + dy, start.left.z,
                                         start.left.yaw),
                           right=FootPose(start.right.x + dx, start.right.y + dy,
                                          start.right.z, start.right.yaw),
                           support=start.support)
            previous = None
        with self.busy("planning", self.config.plan_stall_s, cpu=True):
            result, staged = self._plan_towards(planner, grid, start, walk.goal, previous,
                                                timing)
            if (not result.ok and self.config.replan.budget > 0
                    and np.isfinite(grid.height_at(walk.goal.x, walk.goal.y))):
                # nothing within the replan's budget: the full one (late, but a plan)
                self.log.info("goal %s: replan after step %d: no plan within %d iterations "
                              "and expansions; with the full budget", walk.goal_id, landed,
                              self.config.replan.budget)
                t0 = time.monotonic()
                full = Planner(grid, self.config.planner, self.capability)
                timing.since("checker", t0)
                result, staged = self._plan_towards(full, grid, start, walk.goal, previous,
                                                    timing)
        if not result.ok or not result.footsteps:
            self.stats.add("replans_failed")
            self.log.info("goal %s: replan after step %d (%s) found no plan: %s", walk.goal_id,
                          landed, reason, result.reason or "the stance ahead is already there")
            return False
        t0 = time.monotonic()
        if walk.staged and staged and not self._progresses(walk, result, grid):
            # a stage no farther on is walked only when the one walked is blocked (a box
            # moved into it: its remaining steps break R1-R3 on this map), never into it
            if Planner(grid, self.config.planner, self.capability).check_footsteps(
                    walk.result.stance_after(keep), walk.result.footsteps[keep:]) < 0:
                return False
            reason += "; the stage walked is blocked"
        timing.since("progress", t0)
        plan, ack = self._offer(followed, planned_from, result, staged, timing)
        latency_ms = timing.total_ms
        cpu_ms = timing.cpu_ms
        if plan is None or ack is None or not ack.accepted:
            self.stats.add("replans_refused")
            self.log.info("goal %s: replan after step %d (%s) refused: %s", walk.goal_id,
                          landed, reason, _refusal(plan, ack))
            return False
        self.stats.add("replans")
        self.stats.raise_to("replan_latency_ms_max", round(latency_ms))
        self.log.info("goal %s: replan %s after step %d (%s): %d steps from step %d, "
                      "latency %.0f ms (replan %.0f ms, cpu %.0f ms; %s)%s", walk.goal_id,
                      plan.plan_id, landed, reason, len(plan.footsteps), keep, latency_ms,
                      timing.replan_ms, cpu_ms, timing.text(), " (staged)" if staged else "")
        return True

    def _progresses(self, walk: Walk, result: PlanResult, grid: GridMap) -> bool:
        """Whether a new staging plan ends nearer to the goal than the one walked."""
        field = self._field if self._field is not None else distance_to_goal(
            grid, walk.goal.x, walk.goal.y, self.config.planner.feasibility.dz_max)
        old = field.at(*walk.result.stance_after(len(walk.result.footsteps)).midpoint)
        new = field.at(*result.stance_after(len(result.footsteps)).midpoint)
        return new < old - self.config.replan.staging_progress

    def _plan_standing(self, walk: Walk, grid: GridMap, start: Stance, where: str
                       ) -> tuple[PlanResult, bool] | None:
        """(plan, staged) on from ``start``, where the robot will stand; None (logged) if none.

        The robot stands: its next stage may take the full budget (a cut walk stops
        before an obstacle, and the way round it is long).
        """
        planner = Planner(grid, self.config.planner, self.capability)
        with self.busy("planning", self.config.plan_stall_s, cpu=True):
            result, staged = self._plan_towards(planner, grid, start, walk.goal, None,
                                                stager=self._standing_config)
        if not result.ok or not result.footsteps:
            self.log.info("goal %s: no plan on from %s: %s", walk.goal_id, where,
                          result.reason)
            return None
        return result, staged

    def _next_stage(self, walk: Walk) -> bool:
        """The staging plan is walked: plan again from where the robot stands; False: stop."""
        planned_from = walk.plan_id
        gait = self._wait_for_gait_state()
        grid = self.planning_map()
        if gait is None or grid is None:
            return False
        left, right = np.asarray(gait.left_foot), np.asarray(gait.right_foot)
        grid = apply_safe_zone(grid, left.tolist(), right.tolist(),
                               self.config.mapping.safe_zone)
        start = Stance(left=FootPose(*map(float, left)), right=FootPose(*map(float, right)),
                       support=self.config.planner.rrt.first_support)
        planned = self._plan_standing(walk, grid, start, "the staging point")
        if planned is None:
            return False
        result, staged = planned
        plan, ack = self._offer(walk, planned_from, result, staged)
        if plan is None or ack is None or not ack.accepted:
            self.log.info("goal %s: next stage refused: %s", walk.goal_id, _refusal(plan, ack))
            return False
        self.log.info("goal %s: next stage %s: %d steps%s", walk.goal_id, plan.plan_id,
                      len(plan.footsteps), " (staged)" if staged else "")
        return True


def _refusal(plan: FootstepPlan | None, ack: PlanAck | None) -> str:
    """Why a plan offered to the gait was not taken (for the log)."""
    if plan is None:
        return "dropped: the walk was cut meanwhile"
    return ack.reason if ack is not None else "no answer"


__all__ = ["WALK_LOST_S", "WalkFollowing"]
