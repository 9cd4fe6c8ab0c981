"""``--planner oracle``: a next-best-view planner that reads the true map and pose, for a lower bound.

It takes the planner's place in a composition (``cogmap explore --planner oracle`` runs this module
as the service named ``planner``), so the harness, motion, perception and belief run as with any
planner, and the run is measured the same way. It is an evaluation process, never part of the
agent: it loads the world, subscribes to ``sim/truth`` (the true pose) and decides with
``evaluation.nbv`` (greedy next-best-view: most unseen reachable area per metre of path).

Like the planner, it answers each new ``BeliefState.step`` of an explore mission with a
``Decision`` and a ``MoveTo``, or a ``Decision`` with ``done`` when nothing worth seeing is left.
Waypoints go to motion in the odom frame with ``believed_start`` the odometry pose, as the frontier
baseline sends them: a world point is carried into the odom frame through the true and the
odometry pose of the same tick (``odom = O ∘ T⁻¹ ∘ world``), so the move is pure odometry from
where the robot stands. Moves are at most ``max_move_m`` long (the agent's longest move), so it
re-plans about as often as the agent.

The secure profile's access control keeps ``sim/truth`` from every agent user, the planner
included: the oracle runs in the open profile only (``cogmap explore`` refuses the combination).

Run by the supervisor as ``python -m evaluation.oracle`` with the planner's parameters.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections import deque
from collections.abc import Iterable

from pydantic import BaseModel, ConfigDict, Field

from evaluation.nbv import NbvSettings, NextBestView, Target, ViewCandidates, along
from runtime.bus import Bus
from runtime.service import Handler, ServiceSpec
from runtime.settings import service_main
from schemas.base import Message, Point2D, Pose2D
from schemas.belief import BeliefState
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.planner import Decision, DecisionDiagnostics, DecisionStage, MoveTo, PlannerMode
from schemas.robot import RobotBody
from schemas.simulator import Odometry, TruthState
from worlds.maps import load_world
from worlds.reachability import world_reach

log = logging.getLogger(__name__)

SPEC = ServiceSpec(
    name="planner",
    subscribes=(BeliefState, Mission, TruthState, Odometry, MoveResult),
    publishes=(Decision, MoveTo),
    republish=(MoveTo,),
)
KEPT_TICKS = 64
"""Recent truth and odometry samples kept to pair them by tick."""


class OracleConfig(BaseModel):
    """The oracle's parameters (given as the planner's: ``--set planner.max_move_m=0.65``).

    The planner's own parameters (``strategy``, ``seed``...) are accepted and ignored, so that a
    composition's planner section can stay as it is.
    """

    model_config = ConfigDict(extra="ignore", frozen=True)

    world: str = Field(description="The world the simulator runs (shipped name, yaml or folder).")
    body: RobotBody = Field(default_factory=RobotBody)
    spacing_m: float = Field(default=0.5, gt=0, le=5, description="Candidate lattice (the coverage ceiling's).")
    min_gain_m2: float = Field(default=0.1, ge=0, description="Done when no candidate would reveal this much.")
    distance_offset_m: float = Field(default=1.0, gt=0, description="Added to path costs in the score.")
    clearance_m: float = Field(default=0.6, ge=0, description="Paths pay extra closer than this to a wall.")
    clearance_weight: float = Field(default=3.0, ge=0)
    safety_m: float = Field(default=0.27, gt=0, description="Motion's safety distance (radius + 0.05 m).")
    tight_weight: float = Field(default=6.0, ge=0)
    arrive_m: float = Field(default=0.25, gt=0)
    stop_share: float = Field(default=0.995, gt=0, le=1, description="Done once this share of the reachable "
                              "area has been seen.")
    max_failures: int = Field(default=2, ge=1)
    failure_radius_m: float = Field(default=1.0, ge=0)
    max_move_m: float = Field(default=1.5, gt=0, description="Longest path sent in one MoveTo.")
    waypoint_spacing_m: float = Field(default=0.3, gt=0)
    tolerance_m: float = Field(default=0.15, gt=0)
    move_timeout_s: float = Field(default=60.0, gt=0)
    beam_count: int = Field(default=360, gt=0)
    range_max_m: float = Field(default=12.0, gt=0)

    def settings(self) -> NbvSettings:
        """The decision rule's settings."""
        return NbvSettings(spacing_m=self.spacing_m, min_gain_m2=self.min_gain_m2,
                           distance_offset_m=self.distance_offset_m, clearance_m=self.clearance_m,
                           clearance_weight=self.clearance_weight, safety_m=self.safety_m,
                           tight_weight=self.tight_weight, arrive_m=self.arrive_m, stop_share=self.stop_share,
                           max_failures=self.max_failures,
                           failure_radius_m=self.failure_radius_m, radius_m=self.body.radius_m)


def world_to_odom(point: tuple[float, float], truth: TruthState, odom: Odometry) -> Point2D:
    """A world point in the odom frame, through the true and odometry poses of one tick."""
    dx, dy = point[0] - truth.true_x_m, point[1] - truth.true_y_m
    c, s = math.cos(truth.true_yaw_rad), math.sin(truth.true_yaw_rad)
    fx, fy = c * dx + s * dy, -s * dx + c * dy  # in the robot frame
    c, s = math.cos(odom.odom_yaw_rad), math.sin(odom.odom_yaw_rad)
    return Point2D(x_m=odom.odom_x_m + c * fx - s * fy, y_m=odom.odom_y_m + s * fx + c * fy)


class OracleHandler:
    """The oracle's ``Handler``: truth in, decisions and moves out."""

    def __init__(self, config: OracleConfig):
        self.config = config
        self.world = load_world(config.world)
        t0 = time.perf_counter()
        self.candidates = ViewCandidates(self.world, config.settings(), beam_count=config.beam_count,
                                         range_max_m=config.range_max_m)
        log.info("oracle: %d candidate views of %s in %.1f s", len(self.candidates.points), self.world.name,
                 time.perf_counter() - t0)
        self.nbv: NextBestView | None = None
        self.active = False
        self.last_step = -1
        self.next_goal_id = 1
        self.goal_id = -1
        self.target: Target | None = None
        self.truths: deque[TruthState] = deque(maxlen=KEPT_TICKS)
        self.odometry: deque[Odometry] = deque(maxlen=KEPT_TICKS)
        self._observed_tick = -1
        self._waiting: BeliefState | None = None

    def _ensure_nbv(self, truth: TruthState) -> NextBestView:
        if self.nbv is None:
            reach = world_reach(self.world, truth.start_x_m, truth.start_y_m, self.config.body.radius_m)
            self.nbv = NextBestView(self.world, reach, self.config.settings(), candidates=self.candidates)
            log.info("oracle: %d candidates over the %.1f m² reachable from the start", len(self.nbv.points),
                     reach.area_m2)
        return self.nbv

    def handle(self, msg: Message) -> Iterable[Message]:
        """Dispatch one message; returns the ``Decision`` and ``MoveTo`` to publish, if any."""
        match msg:
            case TruthState():
                return self._on_truth(msg)
            case Odometry():
                self.odometry.append(msg)
            case Mission():
                self._on_mission(msg)
            case BeliefState():
                return self._on_belief(msg)
            case MoveResult():
                if msg.goal_id == self.goal_id and msg.status is not MoveStatus.REACHED and self.target is not None \
                        and self.nbv is not None:
                    self.nbv.fail(self.target.index)
        return []

    def _on_truth(self, truth: TruthState) -> list[Message]:
        self.truths.append(truth)
        nbv = self._ensure_nbv(truth)
        if truth.tick != self._observed_tick:
            nbv.observe(truth.true_x_m, truth.true_y_m, truth.true_yaw_rad)
            self._observed_tick = truth.tick
        if self._waiting is not None and self._pair() is not None:
            belief, self._waiting = self._waiting, None
            return self._on_belief(belief)
        return []

    def _on_mission(self, mission: Mission) -> None:
        if mission.kind is MissionKind.EXPLORE:
            self.active = True
            log.info("oracle: mission %d explore", mission.mission_id)
        else:
            self.active = False
            self._waiting = None
            if mission.kind is MissionKind.REACH:
                log.warning("oracle: mission %d asks to reach a goal; the oracle only explores", mission.mission_id)

    def _pair(self) -> tuple[TruthState, Odometry] | None:
        """The latest truth and odometry of the same tick."""
        odom_by_tick = {o.tick: o for o in self.odometry}
        for truth in reversed(self.truths):
            if truth.tick in odom_by_tick:
                return truth, odom_by_tick[truth.tick]
        return None

    def _on_belief(self, belief: BeliefState) -> list[Message]:
        if not self.active or belief.step <= self.last_step:
            return []
        pair = self._pair()
        if pair is None or self.nbv is None:
            self._waiting = belief  # decide once the truth and odometry of one tick are in
            return []
        self.last_step = belief.step
        truth, odom = pair
        t0 = time.perf_counter()
        target = self.nbv.decide(truth.true_x_m, truth.true_y_m)
        latency_ms = (time.perf_counter() - t0) * 1000.0
        start = Pose2D(x_m=odom.odom_x_m, y_m=odom.odom_y_m, yaw_rad=odom.odom_yaw_rad)
        if target is None:
            self.active = False
            self.target = None
            reason = (f"oracle: exploration complete, {self.nbv.unseen_m2:.2f} m² unseen (no candidate reveals "
                      f"{self.config.min_gain_m2:g} m², or {self.config.stop_share:.1%} seen)")
            log.info("oracle: step %d %s", belief.step, reason)
            return [Decision(stamp_ns=belief.stamp_ns, step=belief.step, mode=PlannerMode.EXPLORE, action=-1,
                             target_place_id=-1, goal_id=-1, latency_ms=latency_ms, done=True, reason=reason,
                             believed_pose=belief.believed,
                             diagnostics=DecisionDiagnostics(stage=DecisionStage.EXPLORE_COMPLETE))]
        waypoints = [world_to_odom(p, truth, odom) for p in along(target.path_m, self.config.max_move_m,
                                                                  self.config.waypoint_spacing_m)]
        goal_id = max(self.next_goal_id, belief.step)
        self.next_goal_id = goal_id + 1
        self.goal_id = goal_id
        self.target = target
        reason = (f"oracle: {target.gain_m2:.2f} m² to see from ({target.xy_m[0]:.2f}, {target.xy_m[1]:.2f}), "
                  f"{target.length_m:.1f} m away ({target.examined} of {len(self.nbv.points)} candidates examined)")
        return [Decision(stamp_ns=belief.stamp_ns, step=belief.step, mode=PlannerMode.EXPLORE, action=-1,
                         target_place_id=-1, goal_id=goal_id, latency_ms=latency_ms, reason=reason,
                         believed_pose=belief.believed,
                         diagnostics=DecisionDiagnostics(stage=DecisionStage.EXPLORE_PATH,
                                                         path_length_m=target.length_m, value_nats=target.gain_m2)),
                MoveTo(stamp_ns=belief.stamp_ns, goal_id=goal_id, waypoints=waypoints, believed_start=start,
                       tolerance_m=self.config.tolerance_m, timeout_s=self.config.move_timeout_s)]


def build(config: OracleConfig, bus: Bus) -> tuple[ServiceSpec, Handler]:
    """The oracle's spec and handler (for ``service_main``); the world is loaded here."""
    return SPEC, OracleHandler(config)


if __name__ == "__main__":
    sys.exit(service_main("planner", OracleConfig, build,
                          description="cogmap oracle: next-best-view exploration on the true map (evaluation only)"))
