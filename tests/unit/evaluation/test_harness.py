"""The harness over a fake bus: the way home of --return-home, the grid query, the progress display."""

from __future__ import annotations

import io
import math

from rich.console import Console

from evaluation.harness import Harness, Limits
from evaluation.progress import ProgressDisplay, progress_line
from evaluation.report import RunRecord, TruthSample, compute_metrics, home_metrics
from schemas.belief import GridRequest, MapSnapshot, MapSnapshotRequest, OccupancyGrid
from schemas.mission import Mission, MissionKind
from schemas.planner import Decision, PlannerMode
from schemas.simulator import TruthState
from tests.contract.examples import EXAMPLES
from tests.fakes import FakeBus
from worlds.maps import world_from_grid

START = (1.0, 2.0, 0.5)


class ScriptedRobot:
    """Answers the harness's missions: explores 1 m along +x (world), then obeys a reach to the origin."""

    def __init__(self, bus: FakeBus, *, reaches_home: bool = True, explore_steps: int = 4):
        self.bus = bus
        self.reaches_home = reaches_home
        self.explore_steps = explore_steps
        self.tick = 0
        self.step = 0
        self.x, self.y = START[0], START[1]
        self.distance = 0.0
        self.missions: list[Mission] = []

    def truth(self) -> None:
        self.tick += 1
        self.bus.inject(TruthState(stamp_ns=self.tick, tick=self.tick, sim_time_s=0.1 * self.tick, true_x_m=self.x,
                                   true_y_m=self.y, true_yaw_rad=START[2], distance_m=self.distance, covered_m2=1.0,
                                   coverage_fraction=min(1.0, 0.2 * self.step), free_area_m2=5.0, contacts=0))

    def move_to(self, x: float, y: float) -> None:
        self.distance += math.hypot(x - self.x, y - self.y)
        self.x, self.y = x, y

    def decide(self, done: bool, mode: PlannerMode) -> None:
        self.step += 1
        self.bus.inject(Decision(stamp_ns=self.step, step=self.step, mode=mode, action=0, target_place_id=0,
                                 goal_id=-1, latency_ms=1.0, done=done))

    def __call__(self, harness: Harness) -> None:
        missions = self.bus.of_type(Mission)
        mission = missions[-1] if missions else None
        if mission is None or mission.kind is MissionKind.STOP:
            self.truth()
            return
        if mission.kind is MissionKind.EXPLORE:
            if self.step >= self.explore_steps:  # said done: idle until a new mission, as the planner does
                self.truth()
                return
            self.move_to(self.x + 0.25, self.y)
            self.truth()
            self.decide(self.step + 1 >= self.explore_steps, PlannerMode.EXPLORE)
        elif mission.kind is MissionKind.REACH and mission.goal_believed is not None:
            assert (mission.goal_believed.x_m, mission.goal_believed.y_m) == (0.0, 0.0)
            assert mission.exploration_weight == 0.0
            if self.reaches_home:
                self.move_to(START[0], START[1])
            self.truth()
            self.decide(self.reaches_home, PlannerMode.GOAL)


def run_harness(*, return_home: bool, reaches_home: bool = True, limits: Limits | None = None):
    bus = FakeBus()
    bus.replies[GridRequest] = lambda _: EXAMPLES[OccupancyGrid]
    bus.replies[MapSnapshotRequest] = lambda _: EXAMPLES[MapSnapshot]
    robot = ScriptedRobot(bus, reaches_home=reaches_home)
    record = RunRecord(world="grid")
    harness = Harness(bus, record, limits=limits or Limits(max_wall_s=20.0, home_max_wall_s=20.0), on_tick=robot)
    robot.truth()
    harness.run(MissionKind.EXPLORE, return_home=return_home)
    harness.close()
    return record, bus


def test_return_home_sends_a_reach_to_the_believed_origin_and_reports_it():
    record, bus = run_harness(return_home=True)
    kinds = [m.kind for m in bus.of_type(Mission)]
    assert kinds[0] is MissionKind.EXPLORE and MissionKind.REACH in kinds and kinds[-1] is MissionKind.STOP
    assert record.finished == "complete" and record.home_finished == "complete"
    assert record.home_from_distance_m == 1.0 and record.home_from_steps == 4
    assert record.grid is not None and record.snapshot is not None
    world = world_from_grid([[False] * 4] * 4, resolution_m=1.0)
    metrics = compute_metrics(record, world)
    assert metrics["returned_home"] is True
    assert metrics["exploration_distance_m"] == 1.0
    assert metrics["home_distance_m"] == 1.0 and metrics["distance_m"] == 2.0
    assert metrics["home_steps"] == 1 and metrics["home_finished"] == "complete"
    assert metrics["home_error_m"] == 0.0


def test_a_way_home_that_stops_short_is_not_returned_home():
    record, _ = run_harness(return_home=True, reaches_home=False,
                            limits=Limits(max_wall_s=20.0, home_max_steps=3, home_max_wall_s=20.0))
    assert record.home_finished == "max_steps"
    metrics = home_metrics(record)
    assert metrics["returned_home"] is False and metrics["home_error_m"] == 1.0
    assert metrics["home_steps"] == 3 and metrics["home_distance_m"] == 0.0


def test_without_return_home_there_is_no_reach_and_no_home_metrics():
    record, bus = run_harness(return_home=False)
    assert MissionKind.REACH not in [m.kind for m in bus.of_type(Mission)]
    assert set(home_metrics(record).values()) == {None}


def test_home_metrics_judge_by_the_true_start():
    record = RunRecord(world="w", start_pose=(1.0, 1.0, 0.0), return_home=True, home_from_distance_m=10.0,
                       home_from_steps=20, home_finished="complete", steps=31)
    record.truth = [TruthSample(1, 0.1, 5.0, 5.0, 0.0, 10.0, 0.9, 9.0),
                    TruthSample(2, 0.2, 1.3, 1.3, 0.0, 16.0, 0.9, 9.0)]
    metrics = home_metrics(record)
    assert metrics["returned_home"] is True and metrics["home_error_m"] == round(math.hypot(0.3, 0.3), 3)
    assert metrics["home_distance_m"] == 6.0 and metrics["home_steps"] == 11
    record.truth[-1] = TruthSample(2, 0.2, 1.5, 1.3, 0.0, 16.0, 0.9, 9.0)
    assert home_metrics(record)["returned_home"] is False


STATUS = {"phase": "explore", "coverage": 0.4567, "distance_m": 12.34, "steps": 17, "places": 23,
          "decisions_per_s": 1.5, "interventions": 0, "wall_s": 42.0}


def test_progress_off_a_terminal_is_one_plain_line_at_the_end():
    out = io.StringIO()
    display = ProgressDisplay("explore", console=Console(file=out))
    display(STATUS)
    display({**STATUS, "coverage": 0.5, "steps": 18})
    assert out.getvalue() == ""
    display.close()
    text = out.getvalue()
    assert "\x1b" not in text and "\r" not in text
    assert text.splitlines() == [progress_line({**STATUS, "coverage": 0.5, "steps": 18})]
    assert text.startswith("explore: coverage 50.0 %, 12.3 m, 18 steps, 23 places, 1.5 decisions/s, 0 interventions")
    display.close()
    assert out.getvalue() == text


def test_progress_on_a_terminal_draws_a_rich_bar():
    out = io.StringIO()
    with ProgressDisplay("explore", console=Console(file=out, force_terminal=True, width=160)) as display:
        display({**STATUS, "phase": "home"})
    text = out.getvalue()
    assert "\x1b[" in text and "going home" in text and "45.7 %" in text and "places   23" in text


def test_a_belief_is_judged_against_the_truth_of_its_own_observation():
    """A state that answers the scan of tick 3 is paired with the truth of tick 3, not the later teleport."""
    from schemas.base import Pose2D
    from schemas.belief import BeliefState

    bus = FakeBus()
    robot = ScriptedRobot(bus)
    harness = Harness(bus, RunRecord(world="grid"), limits=Limits(max_wall_s=5.0))
    for _ in range(3):
        robot.truth()  # ticks 1-3 at (1, 2)
    robot.x = 9.0  # carried away at tick 4, before the belief answers the observation of tick 3
    robot.truth()
    bus.inject(BeliefState(stamp_ns=300_000_000, seq=1, step=1, map_seq=1, current_place_id=0, confidence=1.0,
                           entropy_nats=0.0, believed=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0), localised=True,
                           place_count=1, view_count=1))
    harness._drain(0.05)
    (sample,) = harness.record.beliefs
    assert (sample.tick, sample.true_x_m) == (3, 1.0)
    harness.close()



def _state(step: int, places: int):
    from schemas.base import Pose2D
    from schemas.belief import BeliefState

    return BeliefState(stamp_ns=step, seq=step, step=step, map_seq=step, current_place_id=0, confidence=1.0,
                       entropy_nats=0.0, believed=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0), localised=True,
                       place_count=places, view_count=1)


def test_a_resumed_belief_whose_map_came_back_smaller_stops_the_run():
    """Before (issue 17, finding 4): ``--resume`` over an emptied belief journal (or one cut short in its
    first record) started a new map over the old one; the run went on and reported success."""
    bus = FakeBus()
    record = RunRecord(world="grid", steps=7, places=12,
                       truth=[TruthSample(40, 4.0, 1.0, 2.0, 0.0, 5.0, 0.8, 40.0, 1.0)])
    harness = Harness(bus, record, limits=Limits(max_wall_s=5.0))
    bus.inject(_state(8, 1))
    harness._drain(0.05)
    assert harness.done_reason == "failed"
    assert record.failure.startswith("belief: its map came back with 1 places where it had 12")
    assert "\n" not in record.failure and record.places == 12, "the record keeps what the run had"
    harness.close()


def test_a_belief_that_kept_its_map_goes_on():
    bus = FakeBus()
    record = RunRecord(world="grid", steps=7, places=12,
                       truth=[TruthSample(40, 4.0, 1.0, 2.0, 0.0, 5.0, 0.8, 40.0, 1.0)])
    harness = Harness(bus, record, limits=Limits(max_wall_s=5.0))
    bus.inject(_state(8, 12))
    bus.inject(_state(9, 14))
    harness._drain(0.05)
    assert not record.failure and record.places == 14
    bus.inject(_state(10, 3))  # a restarted belief that lost its map mid-run
    harness._drain(0.05)
    assert "came back with 3 places where it had 14" in record.failure
    harness.close()
