"""The production explore loop in-process, on the real simulator core, for tests that need lidar.

One ``LidarRun`` drives ``services.simulator.core.Simulator`` and builds the messages the services
would exchange, without a bus:

- an ``Observation`` as perception makes it: ``sector_free_m`` from the tick's ``LaserScan``
  (``services.perception.sectors.scan_sector_distances``), the scan itself, the odometry pose and
  tick, the ``MoveResult`` of the move that led here; the view id is a stand-in for perception's
  view memory (the true position on a ``view_cell_m`` lattice: the same spot gives the same view);
- the belief core's step (``services.belief.core.step``: visibility grid, scan match, frontier
  links, novelty) and its ``MapSnapshot`` / ``BeliefState`` (``services.belief.messages``);
- the planner's decision on ``PlaceGraph.from_snapshot`` (``services.planner.core.decide``);
- a ``MoveTo`` (as the planner adapter builds it) driven by the motion controller core on the
  simulator tick by tick until it ends, giving the ``MoveResult``.

Everything is seeded: the same world, start, seed and choices give the same messages.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from hypothesis import Phase, settings

from schemas.base import Point2D, Pose2D
from schemas.belief import BeliefState, MapSnapshot
from schemas.geometry import sector_step
from schemas.motion import MoveResult
from schemas.perception import Observation
from schemas.planner import MoveTo
from services.belief import core, messages
from services.belief.config import BeliefConfig
from services.motion import controller
from services.motion.config import ControllerConfig
from services.perception.config import SectorConfig
from services.perception.sectors import scan_sector_distances
from services.planner.config import PlannerConfig
from services.planner.core import decide
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, Plan, PlanContext
from services.simulator.config import SimulatorConfig
from services.simulator.core import Simulator
from worlds.maps import World, load_world

LIDAR_SETTINGS = settings(max_examples=4, deadline=None, phases=[Phase.explicit, Phase.reuse, Phase.generate])
"""Hypothesis settings of a property test on ``LidarRun``: each example drives the simulator (about a
second), so a few examples, and no shrinking (a failure would replay dozens of runs: minutes); the
ci profile still derandomizes them."""

MOVE_TIMEOUT_S = 8.0
"""Simulated time a move may take here: a 0.65 m step takes 3.5-5 s; the planner gives 60 s, so a move
into a wall (which the controller keeps trying to get round) would cost 600 ticks."""


@functools.cache
def world(name: str) -> World:
    """A shipped world, loaded once per test session."""
    return load_world(name)


@dataclass
class LidarRun:
    """One robot exploring one world through the real cores (see the module docstring).

    Attributes:
        sim: The simulator (truth: tests may read it, the cores never do).
        belief: The belief after the last observation.
        observations: Every observation made, in order.
        steps: ``core.step`` reports, one per observation.
        decisions: Every plan the planner made (``decide``), in order.
        decided_on: The ``BeliefState`` each of those plans was made on.
    """

    sim: Simulator
    belief_config: BeliefConfig = field(default_factory=BeliefConfig)
    planner_config: PlannerConfig = field(default_factory=PlannerConfig)
    controller_config: ControllerConfig = field(default_factory=ControllerConfig)
    view_cell_m: float = 0.5
    belief: core.Belief = field(init=False)
    observations: list[Observation] = field(default_factory=list)
    steps: list[core.StepReport] = field(default_factory=list)
    decisions: list[Plan] = field(default_factory=list)
    decided_on: list[BeliefState] = field(default_factory=list)
    _views: dict[tuple[int, int], int] = field(default_factory=dict)
    _goal_id: int = 0
    _previous_goal_place: int = -1

    def __post_init__(self) -> None:
        self.belief = core.initial_belief(self.belief_config)

    @classmethod
    def start(cls, world_name: str = "warehouse_mini", *, start_index: int = 0, seed: int = 0,
              **kwargs: object) -> LidarRun:
        """A run at one of the world's start poses, after its first observation."""
        w = world(world_name)
        config = SimulatorConfig(coverage_enabled=False)  # coverage is for evaluation, and a third of a tick
        sim = Simulator(w, config, start=w.starts[start_index % len(w.starts)], seed=seed)
        run = cls(sim, **kwargs)  # type: ignore[arg-type]
        run.believe(run.observe(None))
        return run

    # --- perception ----------------------------------------------------------------------------------

    def observe(self, move: MoveResult | None) -> Observation:
        """The observation at the robot's current tick, as perception would publish it."""
        scan = self.sim.scan_message()
        x, y, yaw = self.sim.odom_pose
        sectors = scan_sector_distances(scan, odom_yaw_rad=yaw,
                                        config=SectorConfig(body=self.belief_config.body))
        tx, ty, _ = self.sim.true_pose
        key = (round(tx / self.view_cell_m), round(ty / self.view_cell_m))
        is_new = key not in self._views
        view_id = self._views.setdefault(key, len(self._views))
        return Observation(stamp_ns=self.sim.stamp_ns, step=len(self.observations), view_id=view_id,
                           match_score=1.0 if is_new else 0.9, is_new_view=is_new, view_count=len(self._views),
                           sector_free_m=[float(d) for d in sectors], odom=Pose2D(x_m=x, y_m=y, yaw_rad=yaw),
                           move=move, tick=self.sim.tick, scan=scan)

    # --- belief --------------------------------------------------------------------------------------

    def believe(self, obs: Observation) -> core.StepReport:
        """One belief step on ``obs``."""
        self.belief, report = core.step(self.belief, obs, self.belief_config)
        self.observations.append(obs)
        self.steps.append(report)
        return report

    def snapshot(self) -> MapSnapshot:
        """The belief's whole map, as it serves it."""
        return messages.map_snapshot(self.belief, seq=len(self.steps), config=self.belief_config)

    def state(self) -> BeliefState:
        """The belief state, as it publishes it."""
        return messages.belief_state(self.belief, seq=len(self.steps), map_seq=len(self.steps), top=8,
                                     stamp_ns=self.observations[-1].stamp_ns)

    # --- planner -------------------------------------------------------------------------------------

    def context(self, goal: Goal | None = None) -> PlanContext:
        """What the planner decides on: a graph from the snapshot, the state, the goal, the commitment."""
        return PlanContext(PlaceGraph.from_snapshot(self.snapshot()), self.state(), goal or Goal("explore"),
                           previous_goal_place_id=self._previous_goal_place)

    def decide(self, goal: Goal | None = None) -> Plan:
        """The planner's decision now (recorded; its target is the next decision's commitment)."""
        ctx = self.context(goal)
        plan = decide(ctx, self.planner_config)
        self.decisions.append(plan)
        self.decided_on.append(ctx.belief)
        self._previous_goal_place = plan.goal_place_id
        return plan

    # --- motion --------------------------------------------------------------------------------------

    def move_to(self, plan: Plan) -> MoveTo:
        """The ``MoveTo`` the planner adapter sends for ``plan`` (which must have waypoints)."""
        self._goal_id += 1
        believed = self.belief
        start = plan.start or Pose2D(x_m=believed.believed_x_m, y_m=believed.believed_y_m,
                                     yaw_rad=believed.believed_yaw_rad)
        return MoveTo(stamp_ns=self.sim.stamp_ns, goal_id=self._goal_id, waypoints=plan.waypoints,
                      believed_start=start, tolerance_m=self.planner_config.move_tolerance_m,
                      timeout_s=min(plan.timeout_s or self.planner_config.move_timeout_s, MOVE_TIMEOUT_S),
                      action=plan.action if len(plan.waypoints) == 1 else -1, target_place_id=plan.target_place_id)

    def sector_move(self, action: int) -> MoveTo:
        """A one-step move along sector ``action`` of the believed frame (no planner)."""
        b, body = self.belief, self.belief_config.body
        x, y = sector_step(b.believed_x_m, b.believed_y_m, action, body.sector_count, body.step_m)
        goal = Point2D(x_m=x, y_m=y)
        self._goal_id += 1
        return MoveTo(stamp_ns=self.sim.stamp_ns, goal_id=self._goal_id, waypoints=[goal],
                      believed_start=Pose2D(x_m=b.believed_x_m, y_m=b.believed_y_m, yaw_rad=b.believed_yaw_rad),
                      tolerance_m=self.planner_config.move_tolerance_m, timeout_s=MOVE_TIMEOUT_S, action=action)

    def drive(self, move: MoveTo) -> MoveResult:
        """Run ``move`` through the motion controller on the simulator until it ends."""
        cfg = self.controller_config
        state, _ = controller.start_goal(controller.initial_state(), move, self.sim.odometry_message(), config=cfg)
        for _ in range(math.ceil(move.timeout_s / cfg.control_period_s) + 10):
            out = controller.step(state, self.sim.scan_message(), self.sim.odometry_message(), config=cfg)
            state = out.state
            if out.result is not None:
                return out.result
            self.sim.step(out.twist.v_mps, out.twist.w_radps)
        raise AssertionError(f"move {move.goal_id} did not end within its timeout")

    # --- the loop ------------------------------------------------------------------------------------

    def move_and_observe(self, move: MoveTo) -> Observation:
        """Drive ``move``, then observe (the observation is not yet given to the belief)."""
        return self.observe(self.drive(move))

    def explore(self, decisions: int, goal: Goal | None = None) -> LidarRun:
        """Up to ``decisions`` planner decisions, each driven and observed (stops when one is done)."""
        for _ in range(decisions):
            plan = self.decide(goal)
            if plan.done or not plan.waypoints:
                break
            self.believe(self.move_and_observe(self.move_to(plan)))
        return self
