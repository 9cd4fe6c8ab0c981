"""The fleet's coordination rule (``services.planner.team``) and its use by the path policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.base import Point2D, Pose2D
from schemas.planner import Intent
from services.planner.team import TeamState, claimed, discounted, from_team, make_intent, to_team


def intent(robot: str, step: int, stamp_s: float, pose=(0.0, 0.0), target=(5.0, 0.0), done=False) -> Intent:
    return Intent(stamp_ns=round(stamp_s * 1e9), robot_id=robot, step=step,
                  pose=Pose2D(x_m=pose[0], y_m=pose[1], yaw_rad=0.0),
                  target=Point2D(x_m=target[0], y_m=target[1]) if target else None, done=done)


class Graph:
    """The two fields of a ``PlaceGraph`` the rule reads."""

    def __init__(self, xs, ys):
        self.x_m, self.y_m, self.size = np.asarray(xs, float), np.asarray(ys, float), len(xs)


def test_frames_round_trip_through_the_start_pose() -> None:
    origin = (2.0, -1.0, math.pi / 2)
    assert to_team(origin, 1.0, 0.0) == pytest.approx((2.0, 0.0))
    assert from_team(origin, *to_team(origin, 0.3, -0.7)) == pytest.approx((0.3, -0.7))
    msg = make_intent("r1", origin, step=3, stamp_ns=10, pose=Pose2D(x_m=1.0, y_m=0.0, yaw_rad=0.0),
                      target=(0.0, 2.0), done=False)
    assert (msg.pose.x_m, msg.pose.y_m, msg.pose.yaw_rad) == pytest.approx((2.0, 0.0, math.pi / 2))
    assert msg.target is not None and (msg.target.x_m, msg.target.y_m) == pytest.approx((0.0, -1.0))


def test_only_intents_from_before_the_decision_count() -> None:
    state = TeamState("r0")
    state.observe(intent("r0", 1, 1.0))  # its own: ignored
    state.observe(intent("r1", 1, 1.0, target=(5.0, 0.0)))
    state.observe(intent("r1", 2, 2.0, target=(9.0, 0.0)))  # made at the same tick as the decision
    view = state.view(round(2.0 * 1e9), (0.0, 0.0, 0.0))
    assert view.targets.tolist() == [[5.0, 0.0]]
    assert view.trail.tolist() == [[0.0, 0.0]]
    later = state.view(round(2.5 * 1e9), (0.0, 0.0, 0.0))
    assert later.targets.tolist() == [[9.0, 0.0]]
    assert state.view(0, (0.0, 0.0, 0.0)).empty


def test_a_robot_that_is_done_claims_no_target() -> None:
    state = TeamState("r0")
    state.observe(intent("r1", 1, 1.0, done=True))
    view = state.view(round(5e9), (0.0, 0.0, 0.0))
    assert not len(view.targets) and len(view.trail) == 1


def test_places_near_a_target_or_a_trail_are_claimed_and_discounted() -> None:
    state = TeamState("r0")
    state.observe(intent("r1", 1, 1.0, pose=(0.0, 10.0), target=(5.0, 0.0)))
    view = state.view(round(5e9), (0.0, 0.0, 0.0))
    graph = Graph([5.5, 8.5, 0.5, 20.0], [0.0, 0.0, 9.0, 20.0])
    about, seen = claimed(graph, view, target_radius_m=3.0, trail_radius_m=2.0)  # type: ignore[arg-type]
    assert about.tolist() == [True, False, False, False] and seen.tolist() == [False, False, True, False]
    mask = about | seen
    gain = np.array([4.0, 2.0, -np.inf, 1.0])
    assert discounted(gain, mask, 1.0).tolist() == [0.0, 2.0, -np.inf, 1.0]
    assert discounted(gain, mask, 0.5).tolist() == [2.0, 2.0, -np.inf, 1.0]


def _corridor_plan(team_view, previous: int = -1):
    from services.planner.config import PlannerConfig
    from services.planner.core import decide
    from services.planner.plan import Goal, PlanContext
    from tests.unit.planner.maps import belief_at
    from tests.unit.planner.test_novelty import _corridor, _with_novelty

    cells, u = _corridor()
    here = list(cells).index((0, 0))
    east, west = list(cells).index((3, 0)), list(cells).index((-4, 0))
    g = _with_novelty(u, {east: 10.0, west: 9.0})
    plan = decide(PlanContext(g, belief_at(u, here), Goal("explore"), team=team_view), PlannerConfig())
    return plan, g, east, west


def test_a_robot_leaves_the_place_another_robot_heads_for_and_goes_on_when_only_that_is_left() -> None:
    alone, g, east, west = _corridor_plan(None)
    assert alone.goal_place_id == east
    state = TeamState("r0")
    ex, ey = float(g.x_m[g.index_of(east)]), float(g.y_m[g.index_of(east)])
    state.observe(intent("r1", 1, 1.0, pose=(40.0, 40.0), target=(ex, ey)))
    plan, *_ = _corridor_plan(state.view(round(5e9), (0.0, 0.0, 0.0)))
    assert plan.goal_place_id == west and not plan.done  # east is the other robot's: west is left to this one
    wx, wy = float(g.x_m[g.index_of(west)]), float(g.y_m[g.index_of(west)])
    state.observe(intent("r2", 1, 1.0, pose=(40.0, 40.0), target=(wx, wy)))
    both, *_ = _corridor_plan(state.view(round(5e9), (0.0, 0.0, 0.0)))
    assert not both.done and both.goal_place_id == east  # both about to be seen: the best of them, not a stop
    trail = TeamState("r0")
    for k, (x, y) in enumerate([(ex, ey), (wx, wy)]):
        trail.observe(intent("r1", k + 1, 1.0 + k, pose=(x, y), target=None))
    seen, *_ = _corridor_plan(trail.view(round(5e9), (0.0, 0.0, 0.0)))
    assert seen.done  # another robot has been at both: the team has seen them, nothing is left
