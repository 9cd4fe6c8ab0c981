"""The mission harness: sends a mission, watches the run on the bus, intervenes like a person would.

It listens to everything (ground truth included: it is the evaluator, not an agent service), keeps
a ``RunRecord`` for the report, and ends the run when the planner says exploration is complete or a
limit is hit. Interventions follow the paper: when the robot makes no progress for
``no_progress_s`` of simulated time, one intervention is counted and the robot is put back at the
last place it reached. If the loop goes quiet for ``kick_after_s`` of wall time (a lost message), the
mission is re-sent so perception looks again; those kicks are counted too.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn

from evaluation.report import BeliefSample, DecisionSample, RunRecord, TruthSample, save_record
from runtime.bus import Bus
from schemas.base import Message, Point2D
from schemas.belief import BeliefState, GridRequest, MapSnapshot, MapSnapshotRequest, OccupancyGrid
from schemas.health import Health
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from schemas.planner import Decision
from schemas.simulator import SimCommand, TruthState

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


class Harness:
    """Runs one mission over ``bus`` and records it."""

    def __init__(self, bus: Bus, record: RunRecord, *, limits: Limits,
                 progress: Callable[[dict[str, Any]], None] | None = None, record_path: Path | None = None,
                 on_tick: Callable[[Harness], None] | None = None):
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
        self.last_reached: tuple[float, float, float] | None = None
        self.anchor: tuple[float, float, float] | None = None  # (x, y, sim time) of the last progress
        self.mission_id = int(time.time()) % 1_000_000
        self.command_id = 0
        self.done_reason = ""
        self._seen_events: set[tuple[str, int]] = set()
        self._last_new = False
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
        """Publish a mission with a new id."""
        self.mission_id += 1
        self.bus.publish(Mission(mission_id=self.mission_id, kind=kind, **fields))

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
        if self.record.return_home:
            self._go_home()
        self.record.wall_s = self._wall_before + time.monotonic() - t0
        if self.progress is not None:
            self.progress(self.status(self.record.wall_s))
        self.record.snapshot = self.bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=5.0)
        if self.record.snapshot is not None:
            self.record.places = len(self.record.snapshot.places)
        self.record.grid = self.bus.query(GridRequest(), OccupancyGrid, timeout_s=5.0)
        self.send_mission(MissionKind.STOP)
        self.record.rejected_messages = sum(h.rejected_total for h in self.health.values())
        self.record.service_handle_ms = {name: service_costs(h) for name, h in sorted(self.health.items())}
        if self.record_path is not None:
            save_record(self.record_path, self.record)
        return self.record

    def _go_home(self) -> None:
        """Drive back to the believed origin (where the run started) within the ``home_*`` limits."""
        record, limits = self.record, self.limits
        self._settle()
        if record.home_from_distance_m is None:
            record.home_from_distance_m = self.truth.distance_m if self.truth is not None else 0.0
            record.home_from_steps = record.steps
        assert record.home_from_steps is not None
        # A decision of the exploration still in flight must not end the way home: only decisions on
        # a belief step after the last one seen answer the reach mission.
        self._done_after_step = max((d.step for d in record.decisions), default=-1)
        self._step_limit = record.home_from_steps + limits.home_max_steps
        self._distance_limit_m = record.home_from_distance_m + limits.home_max_distance_m
        self.done_reason = ""
        log.info("going home from %.1f m: a reach mission to the believed origin", record.home_from_distance_m)
        self._follow(MissionKind.REACH, {"goal_believed": Point2D(x_m=0.0, y_m=0.0), "exploration_weight": 0.0},
                     wall_deadline=time.monotonic() + limits.home_max_wall_s)
        record.home_finished = self.done_reason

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
            if self._drain(0.1):
                last_activity = time.monotonic()
            now = time.monotonic()
            returned = self._take_returned()
            if returned:
                log.info("%s came back: re-sending the mission", ", ".join(sorted(returned)))
                self.record.recovery_missions += 1
                self.send_mission(mission_kind, **mission)
                last_activity = now
            elif now - last_activity > self.limits.kick_after_s:
                log.warning("no activity for %.0f s: re-sending the mission", self.limits.kick_after_s)
                self.record.kicks += 1
                self.send_mission(mission_kind, **mission)
                last_activity = now
            if now > wall_deadline:
                self.done_reason = "max_wall_s"
            if self.progress is not None and now >= next_progress:
                self.progress(self.status(now - self._t0))
                next_progress = now + 0.5
            if self.record_path is not None and now >= next_save:
                self.record.wall_s = self._wall_before + now - self._t0
                save_record(self.record_path, self.record)
                next_save = now + 2.0
            if self.on_tick is not None:
                self.on_tick(self)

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
                d = msg.diagnostics
                self.record.decisions.append(DecisionSample(
                    msg.step, t.sim_time_s if t else 0.0, t.distance_m if t else 0.0,
                    t.coverage_fraction if t else 0.0, msg.mode.value, msg.action, msg.target_place_id,
                    msg.latency_ms, msg.reason, stage=d.stage.value if d else "",
                    goal_place_id=d.goal_place_id if d else -1, path_steps=d.path_steps if d else None,
                    info_gain_nats=d.info_gain_nats if d else None, value_nats=d.value_nats if d else None))
                if msg.done and msg.step > self._done_after_step:
                    self.done_reason = "complete"
                elif self.record.steps >= self._step_limit:
                    self.done_reason = "max_steps"
            case MoveResult():
                self._last_result_goal_id = max(self._last_result_goal_id, msg.goal_id)
                if msg.status == MoveStatus.REACHED and self.truth is not None:
                    self.last_reached = (self.truth.true_x_m, self.truth.true_y_m, self.truth.true_yaw_rad)
            case Observation():
                if self.truth is not None:
                    self.record.observation_points.append((self.truth.true_x_m, self.truth.true_y_m))
            case Health():
                self.health[msg.service] = msg

    def _on_truth(self, t: TruthState) -> None:
        if self.truth is not None and t.tick <= self.truth.tick and t.distance_m == self.truth.distance_m:
            return
        self.truth = t
        self.record.truth.append(TruthSample(t.tick, t.sim_time_s, t.true_x_m, t.true_y_m, t.true_yaw_rad,
                                             t.distance_m, t.coverage_fraction, t.covered_m2))
        if t.distance_m >= self._distance_limit_m:
            self.done_reason = "max_distance_m"
        if self.anchor is None or math.hypot(t.true_x_m - self.anchor[0], t.true_y_m - self.anchor[1]) >= \
                self.limits.progress_m:
            self.anchor = (t.true_x_m, t.true_y_m, t.sim_time_s)
        elif t.sim_time_s - self.anchor[2] >= self.limits.no_progress_s:
            self._intervene(t)

    def _intervene(self, t: TruthState) -> None:
        target = self.last_reached or self.record.start_pose
        self.record.interventions += 1
        self.command_id += 1
        log.warning("no progress for %.0f s of simulated time: intervention %d, robot put back at (%.2f, %.2f)",
                    self.limits.no_progress_s, self.record.interventions, target[0], target[1])
        self.bus.publish(SimCommand(command_id=self.command_id, kind="teleport", true_x_m=target[0],
                                    true_y_m=target[1], true_yaw_rad=target[2]))
        self.anchor = (target[0], target[1], t.sim_time_s)

    def _on_belief(self, b: BeliefState) -> None:
        self.belief = b
        self.record.places = b.place_count
        self.record.views = b.view_count
        t = self.truth
        if t is not None:
            self.record.beliefs.append(BeliefSample(
                b.step, t.tick, t.sim_time_s, t.true_x_m, t.true_y_m, t.true_yaw_rad, b.believed.x_m,
                b.believed.y_m, b.believed.yaw_rad, b.current_place_id, b.localised, b.confidence))

    def close(self) -> None:
        """Undeclare the harness's subscriptions."""
        for sub in self._subs:
            sub.undeclare()


def progress_line(status: dict[str, Any], label: str = "explore") -> str:
    """The run's status (``Harness.status``) as one plain line."""
    phase = "going home" if status.get("phase") == "home" else label
    return (f"{phase}: coverage {status['coverage'] * 100:.1f} %, {status['distance_m']:.1f} m, "
            f"{status['steps']} steps, {status['places']} places, {status['decisions_per_s']:.1f} decisions/s, "
            f"{status['interventions']} interventions, {status['wall_s']:.0f} s")


class ProgressDisplay:
    """Live progress of a run on stderr, called with each ``Harness.status``.

    On a terminal it is a ``rich`` progress bar of the coverage with the distance, steps, places,
    decisions per second, interventions and wall time, redrawn in place. Anywhere else (CI, a pipe, a
    file) it draws nothing while the run goes on and writes one plain ``progress_line`` when closed,
    so logs hold no escape codes.

    Args:
        label: What the run does (``explore``, ``reach``); the way home shows as ``going home``.
        console: Where to draw (default: a console on stderr).
    """

    def __init__(self, label: str = "explore", *, console: Console | None = None):
        self.console = console or Console(stderr=True)
        self.label = label
        self.last: dict[str, Any] | None = None
        self._progress: Progress | None = None
        self._task: TaskID | None = None
        if self.console.is_terminal:
            self._progress = Progress(
                TextColumn("{task.description:<10}"), BarColumn(bar_width=30),
                TextColumn("{task.percentage:5.1f} %"), TextColumn("{task.fields[distance_m]:7.1f} m"),
                TextColumn("step {task.fields[steps]:>4}"), TextColumn("places {task.fields[places]:>4}"),
                TextColumn("{task.fields[decisions_per_s]:4.1f} dec/s"),
                TextColumn("interventions {task.fields[interventions]}"), TextColumn("{task.fields[wall_s]:5.0f} s"),
                console=self.console, refresh_per_second=4)
            self._progress.start()
            self._task = self._progress.add_task(label, total=100.0, distance_m=0.0, steps=0, places=0,
                                                 decisions_per_s=0.0, interventions=0, wall_s=0.0)

    def __call__(self, status: dict[str, Any]) -> None:
        """Show ``status``."""
        self.last = status
        if self._progress is not None and self._task is not None:
            description = "going home" if status.get("phase") == "home" else self.label
            self._progress.update(self._task, completed=100.0 * status["coverage"], description=description,
                                  distance_m=status["distance_m"], steps=status["steps"], places=status["places"],
                                  decisions_per_s=status["decisions_per_s"], interventions=status["interventions"],
                                  wall_s=status["wall_s"])

    def close(self) -> None:
        """Stop the bar (it stays on screen), or write the plain final line when not on a terminal."""
        if self._progress is not None:
            self._progress.stop()
            self._progress = None
        elif self.last is not None:
            self.console.print(progress_line(self.last, self.label), markup=False, highlight=False, soft_wrap=True)
            self.last = None

    def __enter__(self) -> ProgressDisplay:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
