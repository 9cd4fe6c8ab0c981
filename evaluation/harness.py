"""The mission harness: sends a mission, watches the run on the bus, intervenes like a person would.

It listens to everything (ground truth included: it is the evaluator, not an agent service), keeps
a ``RunRecord`` for the report, and ends the run when the planner says exploration is complete or a
limit is hit. Interventions follow the paper (when the robot makes no progress for
``no_progress_s`` of simulated time it is put back at the last place it reached); the simulator
applies the rule in simulated time (``SimulatorConfig.interventions``, so they happen at the same
tick on any machine) and the harness counts them from ``TruthState.interventions``.
If the loop goes quiet for ``kick_after_s`` of wall time, or a service's
liveliness token comes back (it restarted), the current mission is re-sent with the *same* id: a
service that lost it (a restarted planner) gets it again, the others ignore it, and nothing the
robot decides depends on when the harness grew impatient (mission ids count up from the record's
``last_mission_id``, never from the clock). Those kicks are counted. A service that reports a fatal
error in its ``Health`` (or that its supervisor reports failed) ends the run ``failed``, and so does
a belief whose map comes back smaller than one it published (a damaged or emptied checkpoint
under ``--resume`` or a restart).
"""

from __future__ import annotations

import logging
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evaluation.report import RunRecord, belief_sample, decision_sample, save_record, truth_sample
from runtime.bus import Bus
from runtime.files import describe_os_error
from schemas.base import Message, Point2D
from schemas.belief import BeliefState, GridRequest, MapSnapshot, MapSnapshotRequest, OccupancyGrid
from schemas.health import Health
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult
from schemas.perception import Observation
from schemas.planner import Decision
from schemas.simulator import TruthState

log = logging.getLogger(__name__)


def service_costs(health: Health) -> dict[str, float]:
    """What a service's last ``Health`` says it costs.

    Returns:
        ``p50``, ``p99``, ``max``: handle time over its last 256 messages, ms; ``rss_peak_mb``: its
        peak resident memory, MB.
    """
    return {"p50": round(health.handle_ms_p50, 3), "p99": round(health.handle_ms_p99, 3),
            "max": round(health.handle_ms_max, 3), "rss_peak_mb": round(health.rss_peak_mb, 1)}


@dataclass
class Limits:
    """When a run ends if the planner does not say it is complete.

    The ``home_*`` limits bound the way home of ``run(return_home=True)``, counted from where it began.
    """

    max_steps: int = 1500
    max_distance_m: float = 400.0
    max_wall_s: float = 900.0
    no_progress_s: float = 60.0
    progress_m: float = 0.5
    kick_after_s: float = 8.0
    home_max_steps: int = 400
    home_max_distance_m: float = 200.0
    home_max_wall_s: float = 300.0


@dataclass(frozen=True)
class MissionSpan:
    """One mission of several in a record (``Harness.pursue``): how it ended and where its samples are.

    ``truth_from`` is the last truth sample before the mission began (its start), the other ranges
    are the samples the mission added (``[from, to)`` slices of the record's lists).
    """

    finished: str
    truth_from: int
    truth_to: int
    decisions_from: int
    decisions_to: int
    beliefs_from: int
    beliefs_to: int
    interventions: int
    wall_s: float


class Harness:
    """Runs one mission over ``bus`` and records it."""

    def __init__(self, bus: Bus, record: RunRecord, *, limits: Limits,
                 progress: Callable[[dict[str, Any]], None] | None = None, record_path: Path | None = None,
                 on_tick: Callable[[Harness], None] | None = None,
                 check_failed: Callable[[], str | None] | None = None):
        self.bus = bus
        self.record = record
        self.record_path = record_path
        self.on_tick = on_tick
        self.resumed = bool(record.truth)
        self.limits = limits
        self.progress = progress
        self.inbox: queue.Queue[Message] = queue.Queue()
        self.health: dict[str, Health] = {}
        self.truth: TruthState | None = None
        self.belief: BeliefState | None = None
        self.mission_id = record.last_mission_id
        self.mission: Mission | None = None
        self.check_failed = check_failed
        self.done_reason = ""
        self._seen_events: set[tuple[str, int]] = set()
        self._last_new = False
        self._ticked = False  # a new simulated tick arrived since the loop last looked: the robot drives
        self._subs = [bus.subscribe(cls, self.inbox.put, self._reject) for cls in
                      (TruthState, BeliefState, Decision, MoveResult, Observation)]
        self._subs.append(bus.subscribe(Health, self.inbox.put, self._reject, service="*"))
        self._lost: set[str] = set()
        self._returned: queue.Queue[str] = queue.Queue()
        self._subs.append(bus.watch_alive(self._on_alive))
        self._step_limit = limits.max_steps
        self._done_after_step = -1
        self._last_goal_id = -1  # the MoveTo of the latest decision, and the latest one that reported
        self._last_result_goal_id = -1
        self._distance_limit_m = limits.max_distance_m
        self._t0 = time.monotonic()
        self._wall_before = record.wall_s
        # The belief makes a step durable before it publishes its state, and never drops a place: a
        # map with fewer places than one it published (a resumed or restarted belief whose
        # checkpoint was emptied or cut short before its first step) lost what the run had built.
        self._places_floor = record.places

    def _on_alive(self, service: str, alive: bool) -> None:
        """A service that comes back (a restart, or the router's) missed the mission: note it."""
        if not alive:
            self._lost.add(service)
        elif service in self._lost:
            self._lost.discard(service)
            self._returned.put(service)

    def _reject(self, key: str, exc: Exception) -> None:
        log.debug("harness ignored a bad payload on %s: %s", key, exc)

    def send_mission(self, kind: MissionKind, **fields: Any) -> None:
        """Publish a mission with a new id (saved in the record first, so a resumed run never reuses it)."""
        self.mission_id += 1
        self.record.last_mission_id = self.mission_id
        self._save()
        self.mission = Mission(mission_id=self.mission_id, kind=kind, **fields)
        self.bus.publish(self.mission)

    def resend_mission(self) -> None:
        """Publish the current mission again, same id: only a service that lost it acts on it."""
        if self.mission is not None:
            self.bus.publish(self.mission)

    def run(self, mission_kind: MissionKind = MissionKind.EXPLORE, *, return_home: bool = False,
            **mission: Any) -> RunRecord:
        """Send the mission and follow the run until it ends; returns the record.

        Args:
            mission_kind: Explore or reach.
            return_home: After the mission ends (on ``done`` or a step, distance or wall limit), drive
                back to the start: a reach mission to the believed origin, the start in the believed
                frame, with its own limits (``Limits.home_*``). A resumed run that was already on its way
                home goes on with that.
            **mission: Further ``Mission`` fields (goal, weights).
        """
        t0 = time.monotonic()
        deadline_truth = time.monotonic() + 10
        while self.truth is None and time.monotonic() < deadline_truth:
            self._drain(0.1)
        if self.truth is not None and not self.resumed:
            self.record.start_pose = (self.truth.true_x_m, self.truth.true_y_m, self.truth.true_yaw_rad)
        self._wall_before = self.record.wall_s
        self._t0 = t0
        self.record.return_home = self.record.return_home or return_home
        if self.record.home_from_distance_m is None:
            self._follow(mission_kind, mission, wall_deadline=t0 + self.limits.max_wall_s)
            self.record.finished = self.done_reason
            if not self.record.failure and not self.record.return_home:
                # The last decision's move is under way when a limit ends the run: let it end, so that
                # where the run stops (and a later reach starts) does not depend on the machine's load.
                self._settle()
        if self.record.return_home and not self.record.failure:
            self._go_home()
        self.record.wall_s = self._wall_before + time.monotonic() - t0
        if self.progress is not None:
            self.progress(self.status(self.record.wall_s))
        if not self.record.failure:
            self.record.snapshot = self.bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=5.0)
            if self.record.snapshot is not None:
                self.record.places = len(self.record.snapshot.places)
            self.record.grid = self.bus.query(GridRequest(), OccupancyGrid, timeout_s=5.0)
        self.send_mission(MissionKind.STOP)
        self.record.rejected_messages = sum(h.rejected_total for h in self.health.values())
        self.record.service_handle_ms = {name: service_costs(h) for name, h in sorted(self.health.items())}
        self._save()
        return self.record

    def _go_home(self) -> None:
        """Drive back to the believed origin (where the run started) within the ``home_*`` limits."""
        record, limits = self.record, self.limits
        self._settle()
        if record.home_from_distance_m is None:
            record.home_from_distance_m = self.truth.distance_m if self.truth is not None else 0.0
            record.home_from_steps = record.steps
        assert record.home_from_steps is not None
        log.info("going home from %.1f m: a reach mission to the believed origin", record.home_from_distance_m)
        self._next_mission(steps_from=record.home_from_steps, max_steps=limits.home_max_steps,
                           distance_from_m=record.home_from_distance_m, max_distance_m=limits.home_max_distance_m)
        self._follow(MissionKind.REACH, {"goal_believed": Point2D(x_m=0.0, y_m=0.0), "exploration_weight": 0.0},
                     wall_deadline=time.monotonic() + limits.home_max_wall_s)
        record.home_finished = self.done_reason

    def _next_mission(self, *, steps_from: int, max_steps: int, distance_from_m: float, max_distance_m: float) -> None:
        """Limits and the done rule of a mission that follows another (the way home, the next goal)."""
        # A decision of the previous mission still in flight must not end this one: only decisions on
        # a belief step after the last one seen answer it.
        self._done_after_step = max((d.step for d in self.record.decisions), default=-1)
        self._step_limit = steps_from + max_steps
        self._distance_limit_m = distance_from_m + max_distance_m
        self.done_reason = ""

    def wait_for_truth(self, timeout_s: float = 10.0) -> bool:
        """Handle the bus until the simulator's truth arrives (at most ``timeout_s``); whether it did."""
        deadline = time.monotonic() + timeout_s
        while self.truth is None and time.monotonic() < deadline:
            self._drain(0.1)
        return self.truth is not None

    def pursue(self, mission_kind: MissionKind, mission: dict[str, Any], *, max_steps: int, max_distance_m: float,
               max_wall_s: float) -> MissionSpan:
        """Run one more mission from where the robot stands, after the previous one has settled.

        Several goals in a row (``evaluation.goals``): each starts at rest, with its own limits
        counted from where it began, and ends on the planner's ``done`` or a limit.

        Returns:
            Where the mission's samples lie in the record, and how it ended.
        """
        if self.record.decisions:
            self._settle()
        truth_from, decisions_from, beliefs_from = len(self.record.truth), len(self.record.decisions), \
            len(self.record.beliefs)
        distance_from = self.truth.distance_m if self.truth is not None else 0.0
        interventions_from = self.record.interventions
        t0 = time.monotonic()
        self._next_mission(steps_from=self.record.steps, max_steps=max_steps, distance_from_m=distance_from,
                           max_distance_m=max_distance_m)
        self.anchor = None
        self._follow(mission_kind, mission, wall_deadline=t0 + max_wall_s)
        self.record.wall_s += time.monotonic() - t0
        return MissionSpan(finished=self.done_reason, truth_from=max(0, truth_from - 1),
                           truth_to=len(self.record.truth),
                           decisions_from=decisions_from, decisions_to=len(self.record.decisions),
                           beliefs_from=beliefs_from, beliefs_to=len(self.record.beliefs),
                           interventions=self.record.interventions - interventions_from,
                           wall_s=time.monotonic() - t0)

    def _settle(self, *, timeout_s: float = 20.0, quiet_s: float = 0.5) -> None:
        """Stop the planner and let the robot's last move end, so that the next mission starts at rest.

        A mission sent while a move is under way makes perception look while the robot moves, and
        measured on warehouse_mini that left the belief unsure of its place for hundreds of steps.
        Returns once the move of the last decision has reported and the loop has been quiet for
        ``quiet_s``, or after ``timeout_s``.
        """
        self.send_mission(MissionKind.STOP)
        deadline = time.monotonic() + timeout_s
        quiet_since = time.monotonic()
        while time.monotonic() < deadline:
            if self._drain(0.1):
                quiet_since = time.monotonic()
            if self._last_result_goal_id >= self._last_goal_id and time.monotonic() - quiet_since >= quiet_s:
                return
        log.warning("the robot's last move did not end within %.0f s; going on", timeout_s)

    def _follow(self, mission_kind: MissionKind, mission: dict[str, Any], *, wall_deadline: float) -> None:
        """Send one mission and handle the bus until ``done_reason`` is set (``done``, a limit, no time left)."""
        self.send_mission(mission_kind, **mission)
        last_activity = time.monotonic()
        next_progress = next_save = 0.0
        while not self.done_reason:
            if self._drain(0.1) or self._ticked:
                last_activity = time.monotonic()
                self._ticked = False
            now = time.monotonic()
            returned = self._take_returned()
            if returned:
                log.info("%s came back: re-sending the mission", ", ".join(sorted(returned)))
                self.record.recovery_missions += 1
                self.resend_mission()
                last_activity = now
            elif now - last_activity > self.limits.kick_after_s:
                log.warning("no activity for %.0f s: re-sending the mission", self.limits.kick_after_s)
                self.record.kicks += 1
                self.resend_mission()
                last_activity = now
            failed = self.check_failed() if self.check_failed is not None else None
            if failed and not self.record.failure:
                self._fail(failed)
            if now > wall_deadline:
                self.done_reason = "max_wall_s"
            if self.progress is not None and now >= next_progress:
                self.progress(self.status(now - self._t0))
                next_progress = now + 0.5
            if self.record_path is not None and now >= next_save:
                self.record.wall_s = self._wall_before + now - self._t0
                self._save()
                next_save = now + 2.0
            if self.on_tick is not None:
                self.on_tick(self)

    def _save(self) -> None:
        """Save the record (``--resume`` goes on from it); a disk that refuses it stops the run."""
        if self.record_path is None:
            return
        try:
            save_record(self.record_path, self.record)
        except OSError as exc:
            if not self.record.failure:
                self._fail(describe_os_error(exc, f"harness: cannot save the run record to {self.record_path}"))

    def _fail(self, line: str) -> None:
        log.info("%s: the run stops", line)  # the caller reports it (once)
        self.record.failure = line
        self.done_reason = "failed"

    def _take_returned(self) -> set[str]:
        names = set()
        while True:
            try:
                names.add(self._returned.get_nowait())
            except queue.Empty:
                return names

    def status(self, wall_s: float) -> dict[str, Any]:
        """What the progress bar shows."""
        t = self.truth
        return {"phase": "home" if self.record.home_from_distance_m is not None else "explore",
                "coverage": t.coverage_fraction if t else 0.0, "distance_m": t.distance_m if t else 0.0,
                "steps": self.record.steps, "places": self.record.places,
                "decisions_per_s": self.record.steps / wall_s if wall_s > 0 else 0.0,
                "interventions": self.record.interventions, "wall_s": wall_s}

    def _drain(self, timeout_s: float) -> bool:
        """Handle what arrived; True if the loop made progress (an observation, belief, decision or move).

        Ground truth and health keep coming while the loop is stuck, so they are not progress.
        """
        progressed = False
        try:
            msg = self.inbox.get(timeout=timeout_s)
        except queue.Empty:
            return False
        while True:
            self._last_new = self._is_new_event(msg)
            progressed |= self._last_new
            self._on(msg)
            try:
                msg = self.inbox.get_nowait()
            except queue.Empty:
                return progressed

    def _is_new_event(self, msg: Message) -> bool:
        """Whether ``msg`` is loop progress not seen before (services re-publish their last event)."""
        match msg:
            case Observation() | BeliefState() | Decision():
                ident: tuple[str, int] = (type(msg).__name__, msg.step)
            case MoveResult():
                ident = ("MoveResult", msg.goal_id)
            case _:
                return False
        if ident in self._seen_events:
            return False
        self._seen_events.add(ident)
        return True

    def _on(self, msg: Message) -> None:
        if isinstance(msg, Observation | BeliefState | Decision | MoveResult) and not self._last_new:
            return
        match msg:
            case TruthState():
                self._on_truth(msg)
            case BeliefState():
                self._on_belief(msg)
            case Decision():
                self.record.steps += 1
                self._last_goal_id = max(self._last_goal_id, msg.goal_id)
                self.record.decision_ms.append(msg.latency_ms)
                t = self.truth
                self.record.decisions.append(decision_sample(msg, t))
                if msg.done and msg.step > self._done_after_step:
                    self.done_reason = "complete"
                elif self.record.steps >= self._step_limit:
                    self.done_reason = "max_steps"
            case MoveResult():
                self._last_result_goal_id = max(self._last_result_goal_id, msg.goal_id)
            case Observation():
                if self.truth is not None:
                    self.record.observation_points.append((self.truth.true_x_m, self.truth.true_y_m))
                    self.record.observation_views.append(msg.view_id)
            case Health():
                self.health[msg.service] = msg
                if msg.error and not self.record.failure:
                    self._fail(msg.error)

    def _on_truth(self, t: TruthState) -> None:
        if self.truth is not None and t.tick <= self.truth.tick and t.distance_m == self.truth.distance_m and \
                t.coverage_ceiling == self.truth.coverage_ceiling:
            return
        if self.truth is None or t.tick > self.truth.tick:
            self._ticked = True
        self.truth = t
        self.record.truth.append(truth_sample(t))
        self.record.reachable_area_m2 = t.reachable_area_m2
        if t.distance_m >= self._distance_limit_m:
            self.done_reason = "max_distance_m"
        if t.interventions > self.record.interventions:  # the simulator's count (kept in its checkpoint)
            self.record.interventions = t.interventions
            log.warning("no progress for %.0f s of simulated time: intervention %d, robot put back at (%.2f, %.2f)",
                        self.limits.no_progress_s, self.record.interventions, t.true_x_m, t.true_y_m)

    def _on_belief(self, b: BeliefState) -> None:
        if b.place_count < self._places_floor:
            if not self.record.failure:
                self._fail(f"belief: its map came back with {b.place_count} places where it had "
                           f"{self._places_floor}: its checkpoint was emptied or damaged (see its log); the run "
                           "stops rather than build a new map over the old one")
            return
        self._places_floor = b.place_count
        self.belief = b
        self.record.places = b.place_count
        self.record.views = b.view_count
        sample = belief_sample(b, self.record.truth)
        if sample is not None:
            self.record.beliefs.append(sample)

    def close(self) -> None:
        """Undeclare the harness's subscriptions."""
        for sub in self._subs:
            sub.undeclare()
