"""A known goal is approached along the shortest known path, however far (issue 6), and a pose goal
between places ends at the pose itself."""

import math

from schemas.base import Pose2D
from schemas.planner import PlannerMode
from services.planner.config import PlannerConfig
from services.planner.core import decide
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, PlanContext
from tests.unit.planner.maps import ACTIONS, STEP_M, belief_at, lattice_map

LONG = PlannerConfig(goal_path_max_m=4.0)  # several places per move, whatever the default


def _corridor(length: int, *, width: int = 1) -> dict:
    return {(i, j): (True, i * width + j) for i in range(length) for j in range(width)}


def _graph(update) -> PlaceGraph:
    g = PlaceGraph(update.action_count)
    g.apply_update(update)
    return g


def _path_length(start, waypoints) -> float:
    pts = [start, *[(w.x_m, w.y_m) for w in waypoints]]
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))


def test_a_goal_beyond_the_search_depth_is_approached_along_the_shortest_known_path():
    cells = _corridor(50)  # 50 places, 31.9 m: beyond the 22-step (14.3 m) search depth
    update = lattice_map(cells)
    g = _graph(update)
    config = LONG
    goal = Goal("reach", view_id=49)
    x, y, steps = 0.0, 0.0, 0
    belief = belief_at(update, 0)
    driven = 0.0
    while steps < 30:
        plan = decide(PlanContext(g, belief, goal), config)
        if plan.done:
            break
        assert plan.waypoints and plan.mode.value == "goal"
        assert all(w.x_m >= x - 1e-9 for w in plan.waypoints), "never backwards along the corridor"
        assert _path_length((x, y), plan.waypoints) <= config.goal_path_max_m + STEP_M + 1e-6
        driven += _path_length((x, y), plan.waypoints)
        x, y = plan.waypoints[-1].x_m, plan.waypoints[-1].y_m
        belief = belief_at(update, round(x / STEP_M), step=steps + 2)  # place id i at (i, 0)
        steps += 1
    assert plan.done and belief.current_place_id == 49
    assert math.isclose(driven, 49 * STEP_M, rel_tol=1e-6)
    assert steps <= math.ceil(49 * STEP_M / config.goal_path_max_m) + 1


def test_a_pose_goal_between_places_ends_at_the_pose():
    cells = _corridor(6, width=2)
    update = lattice_map(cells)
    g = _graph(update)
    goal_xy = (4.5 * STEP_M, 0.5 * STEP_M)  # between four places
    plan = decide(PlanContext(g, belief_at(update, 0), Goal("reach", believed_xy_m=goal_xy)), LONG)
    assert not plan.done and len(plan.waypoints) > 1
    last = plan.waypoints[-1]
    assert math.isclose(last.x_m, goal_xy[0]) and math.isclose(last.y_m, goal_xy[1])
    assert _path_length((0.0, 0.0), plan.waypoints) <= math.hypot(*goal_xy) + STEP_M
    assert plan.candidates and max(plan.candidates, key=lambda c: c.value).action in (0, 1)


def test_the_shortest_path_avoids_a_blocked_shortcut():
    # a U: the direct row 0 -> 2 does not exist (a wall), the way round is the only known path
    cells = {(0, 0): (True, 0), (0, 1): (True, 1), (1, 1): (True, 2), (2, 1): (True, 3), (2, 0): (True, 4)}
    update = lattice_map(cells, diagonal=False)
    g = _graph(update)
    plan = decide(PlanContext(g, belief_at(update, 0), Goal("reach", view_id=4)), LONG)
    assert [(round(w.x_m / STEP_M), round(w.y_m / STEP_M)) for w in plan.waypoints] == [(0, 1), (1, 1), (2, 1), (2, 0)]


def test_a_goal_pose_far_from_every_place_is_reached_through_the_nearest_one():
    # places every 0.65 m along x; the goal pose 1 m off the corridor, beside the last place: no
    # place scores as the goal (sigma 0.5 m), the nearest visited one stands in
    cells = {(i, 0): (True, i % 4) for i in range(0, 8)}
    update = lattice_map(cells, diagonal=False)
    g = PlaceGraph(ACTIONS)
    g.apply_update(update)
    goal = Goal("reach", believed_xy_m=(7 * 0.65, 1.0))
    plan = decide(PlanContext(g, belief_at(update, 0), goal), LONG)
    assert plan.mode is PlannerMode.GOAL and not plan.done and plan.target_place_id == 1
    at_last = decide(PlanContext(g, belief_at(update, 7), goal), LONG)
    assert not at_last.done and math.isclose(at_last.waypoints[-1].y_m, 1.0)  # on to the pose itself
    there = belief_at(update, 7).model_copy(update={"believed": Pose2D(x_m=7 * 0.65, y_m=0.9)})
    assert decide(PlanContext(g, there, goal), LONG).done
