"""Bus adapter of the planner: keeps the map mirror and the mission, calls the core, publishes.

No domain logic here: the decision is ``core.decide``. The adapter owns the two mutable structures
of the core (``PlaceGraph``, ``FrontierState``), asks the belief for a ``MapSnapshot`` when a delta
was missed, asks perception which places a goal picture may show (at every step),
measures the decision latency and turns a ``Plan`` into ``Decision`` + ``MoveTo``. For a goal given
as a picture it asks perception at every decision which places the picture may show and how it
compares with the latest look (``ViewQuery``), and folds the reply into the goal
(``picture.update``) before deciding.

Trigger: one decision per new ``BeliefState.step`` while a mission is active, for both strategies
(the frontier baseline therefore moves at the same rhythm as the belief, one move per
observation, and is compared step for step). A decision that says ``done`` ends the mission: no
``MoveTo``, and no further decision until a new ``Mission``.

Resynchronisation: while a ``MoveTo`` is in flight, only a state that answers it
(``BeliefState.move_goal_id``) is decided on; a state of another mission, or an extra look taken
while the robot moves (after a stall, a restart or a re-sent mission), is skipped, so the loop never
carries two moves at once (``max_skipped_states`` in a row, and it decides anyway). A state whose
step is far beyond the last one is refused (``InputRejected``), a new mission re-reads the belief's
step, and a map that disagrees with the belief's state (place count at the same ``map_seq``) or a
decision that fails is followed by a fresh snapshot.

A fleet (``team.enabled``): every decision also publishes this robot's ``Intent`` (pose and target in
the team frame), and the other robots' intents (``cogmap/*/planner/intent``) are kept
(``team.TeamState``) and given to each decision as ``PlanContext.team``.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

from runtime.bus import Bus
from runtime.files import DamagedFile, describe_os_error, read_verified, write_verified
from runtime.service import Handler, ServiceSpec
from schemas.base import Message
from schemas.belief import BeliefState, MapSnapshot, MapSnapshotRequest, MapUpdate
from schemas.errors import InputRejected, ServiceFailure
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import ViewMatch, ViewQuery
from schemas.planner import Decision, Intent, MoveTo
from schemas.simulator import LaserScan, Odometry
from services.planner.config import PlannerConfig
from services.planner.core import decide
from services.planner.frontier import FrontierState
from services.planner.graph import PlaceGraph
from services.planner.picture import PictureGoal, update
from services.planner.plan import Goal, Plan, PlanContext
from services.planner.team import TeamState, make_intent

log = logging.getLogger(__name__)

DEFAULT_ACTION_COUNT = 13
GOALS_FILE = "goals.json"
"""Action count assumed until the first map arrives (12 sectors + STAY)."""

SPEC = ServiceSpec(
    name="planner",
    subscribes=(BeliefState, MapUpdate, Mission, LaserScan, Odometry, MoveResult),
    publishes=(Decision, MoveTo),
    republish=(MoveTo,),  # scans and odometry in order, every tick: the frontier grid must not depend on speed
)
SENSOR_STREAMS = (LaserScan, Odometry)
"""What only the frontier baseline reads: its own grid. The agent leaves them out (``build``)."""


class PlannerHandler:
    """The planner's ``Handler``: map mirror, mission, decisions."""

    def __init__(self, config: PlannerConfig, bus: Bus) -> None:
        self.config = config
        self.bus = bus
        self.graph: PlaceGraph | None = None
        self.map_gap = False
        self.mission: Mission | None = None
        self.goal: Goal | None = None
        self.active = False
        self.last_step = -1
        self.next_goal_id = 1
        self.frontier = FrontierState()
        self._waiting: BeliefState | None = None
        self._map_wait: BeliefState | None = None  # a state whose map delta has not come yet
        self._goal_place = -1
        self._in_flight = -1  # goal id of the MoveTo sent and not answered yet (-1: none)
        self._goals_file = Path(config.state_dir) / GOALS_FILE if config.state_dir else None
        self._restore_goal_id()
        self._latest_step = -1  # step of the latest BeliefState received
        self._skipped = 0
        self.team = TeamState(bus.robot_id) if config.team.enabled else None

    def _restore_goal_id(self) -> None:
        if self._goals_file is None:
            return
        try:
            payload = read_verified(self._goals_file)
            if payload is not None:
                self.next_goal_id = max(self.next_goal_id, int(json.loads(payload)["next_goal_id"]))
                log.info("planner: goal ids go on from %d", self.next_goal_id)
        except (DamagedFile, OSError, ValueError, KeyError, TypeError) as exc:
            raise ServiceFailure(f"the goal counter {self._goals_file} cannot be read ({exc}); move it aside") from exc

    def _save_goal_id(self) -> None:
        if self._goals_file is None:
            return
        try:
            write_verified(self._goals_file, json.dumps({"next_goal_id": self.next_goal_id}).encode())
        except OSError as exc:
            raise ServiceFailure(describe_os_error(exc, f"cannot save the goal counter to {self._goals_file}")) from exc

    # --- messages -------------------------------------------------------------------------------

    def handle(self, msg: Message) -> Iterable[Message]:
        """Dispatch one message; returns the ``Decision`` and ``MoveTo`` to publish, if any."""
        match msg:
            case MapUpdate():
                self._on_map_update(msg)
                return self._decide_waiting_for_map()
            case Mission():
                self._on_mission(msg)
            case BeliefState():
                return self._on_belief(msg)
            case Odometry():
                self.frontier.observe_odometry(msg)
            case LaserScan():
                if self.config.strategy == "frontier":
                    self.frontier.observe_scan(msg, self.config.frontier)
                if self._waiting is not None and self.frontier.grid is not None and self.frontier.pose is not None:
                    belief, self._waiting = self._waiting, None
                    self.last_step = belief.step - 1
                    return self._on_belief(belief)
            case MoveResult():
                self._on_move_result(msg)
            case Intent():
                if self.team is not None:
                    self.team.observe(msg)
        return []

    def _on_map_update(self, update: MapUpdate) -> None:
        if self.graph is None:
            if update.seq != 0:
                self.map_gap = True
                return
            self.graph = PlaceGraph(update.action_count, step_m=self.config.body.step_m)
        if update.seq <= self.graph.seq:
            return
        if self.map_gap or not self.graph.accepts(update):
            self.map_gap = True
            return
        self.graph.apply_update(update)

    def _decide_waiting_for_map(self) -> list[Message]:
        """Decide on the state that waited for its map delta, once the mirror has it (or a gap needs a snapshot)."""
        belief = self._map_wait
        if belief is None or self.graph is None or (self.graph.is_behind(belief.map_seq) and not self.map_gap):
            return []
        self._map_wait = None
        return self._on_belief(belief)

    def _waits_for_map(self, belief: BeliefState) -> bool:
        """Whether to wait for the delta of ``belief.map_seq`` rather than load a snapshot now.

        The belief publishes a step's ``MapUpdate`` before its ``BeliefState``, but each subscription
        delivers on its own thread, so the state may come first. A snapshot then (what this used to do)
        has the exact novelty where the deltas' is up to ``novelty_publish_delta_m2`` stale: the mirror,
        and the decisions, depended on the machine's load (``cogmap bench determinism``: 1 run in 3 on
        warehouse_small parted at decision 20). The same state again (the belief re-publishes it after
        2 s of quiet) with the delta still missing loads the snapshot.
        """
        if self.graph is None or self.map_gap or not self.graph.is_behind(belief.map_seq):
            return False
        if self._map_wait is not None and self._map_wait.step == belief.step:
            return False
        self._map_wait = belief
        log.debug("planner: step %d: map seq %d not here yet (mirror at %d): waiting for its delta", belief.step,
                  belief.map_seq, self.graph.seq)
        return True

    def _sync_map(self, map_seq: int) -> None:
        if self.graph is not None and not self.map_gap and not self.graph.is_behind(map_seq):
            return
        snapshot = self.bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=self.config.snapshot_timeout_s)
        if snapshot is None:
            log.warning("planner: map at seq %s, belief at %d, and no snapshot came; planning on the old map",
                        None if self.graph is None else self.graph.seq, map_seq)
            return
        self.graph = PlaceGraph.from_snapshot(snapshot)
        self.map_gap = False
        log.info("planner: loaded map snapshot seq %d (%d places)", snapshot.seq, self.graph.size)

    def _on_mission(self, mission: Mission) -> None:
        if self.mission is not None and mission.mission_id == self.mission.mission_id:
            return  # the same mission re-sent (the harness does after a restart): nothing changes
        if self._latest_step >= 0:
            self.last_step = min(self.last_step, self._latest_step)  # a step refused or absurd is forgotten
        self.mission = mission
        if mission.kind is MissionKind.STOP:
            self.active = False
            self.goal = None
            log.info("planner: mission %d stop: idle", mission.mission_id)
            return
        self.active = True
        self._waiting = None
        self._map_wait = None
        self._goal_place = -1
        self.frontier = self.frontier.for_new_mission()
        xy = (mission.goal_believed.x_m, mission.goal_believed.y_m) if mission.goal_believed else None
        kind = "reach" if mission.kind is MissionKind.REACH else "explore"
        picture = PictureGoal() if kind == "reach" and mission.goal_image is not None else None
        self.goal = Goal(kind, view_id=mission.goal_view_id, believed_xy_m=xy,
                         exploration_weight=mission.exploration_weight,
                         preference_weight=mission.preference_weight, picture=picture)
        log.info("planner: mission %d %s (goal view %d, pose %s%s)", mission.mission_id, kind,
                 self.goal.view_id, xy, ", a picture" if picture is not None else "")

    def _look_for_picture(self, belief: BeliefState, graph: PlaceGraph) -> None:
        """Fold perception's view of the goal picture into the goal (``picture.update``)."""
        mission, goal = self.mission, self.goal
        if mission is None or goal is None or goal.picture is None or mission.goal_image is None:
            return
        place = belief.current_place_id if belief.localised else -1
        query = ViewQuery(image=mission.goal_image, at_step=belief.step, at_place_id=place,
                          at_x_m=belief.believed.x_m, at_y_m=belief.believed.y_m)
        match = self.bus.query(query, ViewMatch,
                               timeout_s=self.config.view_query_timeout_s)
        if match is None:
            log.warning("planner: no answer from perception about the goal picture at step %d", belief.step)
        seen = update(goal.picture, match, graph, place_id=belief.current_place_id, step=belief.step,
                      localised=belief.localised, config=self.config.picture,
                      xy=(belief.believed.x_m, belief.believed.y_m))
        if match is not None:
            here = match.here
            log.debug("planner: step %d at place %d%s: goal picture here %s; candidates %s", belief.step,
                     belief.current_place_id, "" if belief.localised else " (not localised)",
                     f"score {here.score:.2f} p {here.probability:.2f} (step {here.step})" if here is not None
                     else "none", ", ".join(f"{c.place_id}: {c.score:.2f}/{c.probability:.2f}"
                                            for c in match.candidates[:4]))
        if seen.rejected != goal.picture.rejected:
            log.info("planner: step %d: the fresh look at place %d does not show the goal (p %.2f): dropped",
                     belief.step, belief.current_place_id, seen.here_probability)
        if seen.probe is not None and goal.picture.probe is None:
            log.info("planner: step %d: the fresh look at place %d may show the goal (p %.2f): looking closer",
                     belief.step, belief.current_place_id, seen.here_probability)
        self.goal = replace(goal, picture=seen)

    def _on_move_result(self, result: MoveResult) -> None:
        if self._in_flight >= 0 and result.goal_id >= self._in_flight:
            self._in_flight = -1
        if result.goal_id == self.frontier.goal_id and result.status is not MoveStatus.REACHED:
            log.debug("planner: frontier move %d %s: blacklisting its target", result.goal_id, result.status)
            self.frontier.fail()

    # --- decisions ------------------------------------------------------------------------------

    def _on_belief(self, belief: BeliefState) -> list[Message]:
        if self.last_step >= 0 and belief.step > self.last_step + self.config.step_window:
            raise InputRejected(f"belief step {belief.step} is more than {self.config.step_window} beyond the "
                                f"last one decided on ({self.last_step})", kind="step_window")
        self._latest_step = belief.step
        if not self.active or self.goal is None or belief.step <= self.last_step:
            return []
        if not self._answers(belief) or self._waits_for_map(belief):
            return []
        self._map_wait = None
        self.last_step = belief.step
        t0 = time.perf_counter()
        self._sync_map(belief.map_seq)
        if self.graph is not None and self.graph.seq == belief.map_seq and self.graph.size != belief.place_count:
            log.warning("planner: map at seq %d has %d places, the belief %d: reloading it", self.graph.seq,
                        self.graph.size, belief.place_count)
            self.map_gap = True
            self._sync_map(belief.map_seq)
        graph = self.graph or PlaceGraph(DEFAULT_ACTION_COUNT, step_m=self.config.body.step_m)
        self._look_for_picture(belief, graph)
        try:
            team = self.team.view(belief.stamp_ns, self.config.team.origin) if self.team is not None else None
            plan = decide(PlanContext(graph, belief, self.goal, self.frontier, self._goal_place, team=team),
                          self.config)
        except Exception:
            self.map_gap = True  # whatever went wrong, the next decision starts from the belief's own map
            raise
        self._goal_place = plan.goal_place_id
        latency_ms = (time.perf_counter() - t0) * 1000.0
        if not plan.done and not plan.waypoints and self.config.strategy == "frontier":
            self._waiting = belief  # no scan yet: decide again when one arrives (else nothing would move)
            return []
        return self._publishable(plan, belief, latency_ms)

    def _answers(self, belief: BeliefState) -> bool:
        """Whether to decide on ``belief``: of this mission, and answering the move in flight if any."""
        mission_id = self.mission.mission_id if self.mission is not None else -1
        reason = ""
        if belief.mission_id >= 0 and belief.mission_id != mission_id:
            reason = f"of mission {belief.mission_id}, not {mission_id}"
        elif self._in_flight >= 0 and belief.move_goal_id < self._in_flight:
            reason = f"not answering move {self._in_flight} (it answers {belief.move_goal_id})"
        if not reason:
            self._skipped = 0
            if belief.move_goal_id >= self._in_flight:
                self._in_flight = -1
            return True
        self._skipped += 1
        if self._skipped >= self.config.max_skipped_states:
            log.warning("planner: %d states in a row skipped (%s): deciding anyway", self._skipped, reason)
            self._skipped = 0
            self._in_flight = -1
            return True
        log.info("planner: step %d skipped: %s", belief.step, reason)
        return False

    def _publishable(self, plan: Plan, belief: BeliefState, latency_ms: float) -> list[Message]:
        out: list[Message] = []
        goal_id = -1
        if plan.waypoints and not plan.done:
            # Goal ids must stay unique across planner restarts (motion and perception skip an id they
            # handled): the belief's step grows for the whole run, so it is a floor.
            goal_id = max(self.next_goal_id, belief.step)
            self.next_goal_id = goal_id + 1
            self._save_goal_id()  # before the goal goes out: a restart never sends this id again
            self._in_flight = goal_id
            out.append(MoveTo(stamp_ns=belief.stamp_ns, goal_id=goal_id, waypoints=plan.waypoints[:10_000],
                              believed_start=plan.start or belief.believed,
                              tolerance_m=self.config.move_tolerance_m,
                              timeout_s=plan.timeout_s or self.config.move_timeout_s,
                              # several waypoints are no single-sector move: no transition to learn
                              action=plan.action if len(plan.waypoints) == 1 else -1,
                              target_place_id=plan.target_place_id))
            if plan.mode.value == "frontier":
                self.frontier.goal_id = goal_id
        decision = Decision(stamp_ns=belief.stamp_ns, step=belief.step, mode=plan.mode, action=plan.action,
                            target_place_id=plan.target_place_id, goal_id=goal_id, candidates=plan.candidates,
                            latency_ms=latency_ms, done=plan.done, reason=plan.reason[:200],
                            believed_pose=belief.believed, diagnostics=plan.diagnostics)
        log.debug("planner: step %d %s action %d -> place %d (%.1f ms): %s", belief.step, plan.mode.value,
                  plan.action, plan.target_place_id, latency_ms, plan.reason)
        if plan.done:
            self.active = False
            log.info("planner: step %d done: %s", belief.step, plan.reason)
        if self.team is not None:
            out.append(self._intent(plan, belief))
        return [decision, *out]

    def _intent(self, plan: Plan, belief: BeliefState) -> Intent:
        """This robot's ``Intent`` for the team: its pose and where its exploration heads."""
        graph = self.graph
        target = None
        for place in (plan.goal_place_id, plan.target_place_id):
            if graph is not None and place >= 0 and graph.has_place(place):
                i = graph.index_of(place)
                target = (float(graph.x_m[i]), float(graph.y_m[i]))
                break
        return make_intent(self.bus.robot_id, self.config.team.origin, step=belief.step, stamp_ns=belief.stamp_ns,
                           pose=belief.believed, target=target, done=plan.done)


def build(config: PlannerConfig, bus: Bus) -> tuple[ServiceSpec, Handler]:
    """The planner's spec and handler (for ``service_main``)."""
    spec = SPEC
    if config.strategy != "frontier":
        # Two fewer deliveries (decode, validate, wake up) per tick: on a 2-core machine those took
        # CPU from the simulator and motion, the lockstep loop's critical path.
        spec = replace(spec, subscribes=tuple(c for c in spec.subscribes if c not in SENSOR_STREAMS))
    if config.team.enabled:
        spec = replace(spec, publishes=(*spec.publishes, Intent), subscribes_all_robots=(Intent,))
    return spec, PlannerHandler(config, bus)
