import math

import pytest

from schemas.planner import DecisionStage, PlannerMode
from services.planner.config import MctsConfig, PlannerConfig
from services.planner.core import decide
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, PlanContext
from tests.unit.planner.maps import ACTIONS, STEP_M, belief_at, lattice_map, sector_of

ARGMAX = PlannerConfig(mcts=MctsConfig(sample_action=False))


def _graph(update):
    g = PlaceGraph(ACTIONS)
    g.apply_update(update)
    return g


def _cell_of(cells, place_id):
    return list(cells)[place_id]


def test_exploration_goes_to_the_unvisited_side():
    cells = {(i, j): (i <= 0, (i * 3 + j) % 5 if i <= 0 else -1) for i in range(-4, 5) for j in range(-1, 2)}
    u = lattice_map(cells)
    here = list(cells).index((0, 0))
    plan = decide(PlanContext(_graph(u), belief_at(u, here), Goal("explore")), ARGMAX)
    assert plan.mode is PlannerMode.EXPLORE and not plan.done
    assert _cell_of(cells, plan.target_place_id)[0] == 1
    assert plan.waypoints[0].x_m == pytest.approx(0.65)
    assert len(plan.candidates) == ACTIONS - 1  # no STAY while exploring
    assert sum(c.probability for c in plan.candidates) == pytest.approx(1.0)


def test_exploration_of_a_far_unvisited_region_beyond_the_depth_limit():
    cells = {(i, 0): (i < 30, i % 7 if i < 30 else -1) for i in range(0, 32)}
    cells.update({(-i, 0): (True, i % 5) for i in range(1, 4)})
    u = lattice_map(cells, diagonal=False)
    here = list(cells).index((5, 0))
    cfg = PlannerConfig(mcts=MctsConfig(sample_action=False, max_depth=4))
    plan = decide(PlanContext(_graph(u), belief_at(u, here), Goal("explore")), cfg)
    assert _cell_of(cells, plan.target_place_id) == (6, 0)


def _two_routes():
    """A ring: start (0,0), goal (6,0); the short way along y=0 is 6 steps, the long way via y=3 is 12."""
    cells = {}
    for i in range(0, 7):
        cells[(i, 0)] = (True, 1)
        cells[(i, 3)] = (True, 1)
    for j in (1, 2):
        cells[(0, j)] = (True, 1)
        cells[(6, j)] = (True, 1)
    cells[(6, 0)] = (True, 9)
    return cells


def test_goal_beyond_the_search_depth_is_approached_along_the_shortest_known_path():
    cells = _two_routes()
    u = lattice_map(cells, diagonal=False)
    here = list(cells).index((0, 0))
    cfg = PlannerConfig(mcts=MctsConfig(sample_action=False, max_depth=2))
    plan = decide(PlanContext(_graph(u), belief_at(u, here), Goal("reach", view_id=9)), cfg)
    assert plan.mode is PlannerMode.GOAL
    assert _cell_of(cells, plan.target_place_id) == (1, 0)
    assert plan.action == sector_of(1, 0)


def test_a_blocked_edge_is_avoided():
    cells = _two_routes()
    start = list(cells).index((0, 0))
    u = lattice_map(cells, diagonal=False, blocked={(start, sector_of(1, 0)): 0.95})
    plan = decide(PlanContext(_graph(u), belief_at(u, start), Goal("reach", view_id=9)), ARGMAX)
    assert _cell_of(cells, plan.target_place_id) == (0, 1)
    blocked = next(c for c in plan.candidates if c.action == sector_of(1, 0))
    assert blocked.collision_cost > 2.5


def test_a_known_goal_30_m_away_is_approached_directly():
    cells = {(i, j): (True, 9 if i == 46 else (i + j) % 4) for i in range(0, 47) for j in range(0, 3)}
    u = lattice_map(cells)
    here = list(cells).index((0, 1))
    plan = decide(PlanContext(_graph(u), belief_at(u, here), Goal("reach", view_id=9)), ARGMAX)
    assert _cell_of(cells, plan.target_place_id)[0] == 1
    assert plan.diagnostics.stage in (DecisionStage.KNOWN_PATH, DecisionStage.TREE_SEARCH)
    assert plan.diagnostics.path_steps >= 45.0  # the goal is 46 cells away, beyond any tree


def test_pose_goal():
    cells = _two_routes()
    u = lattice_map(cells, diagonal=False)
    here = list(cells).index((0, 3))
    goal = Goal("reach", believed_xy_m=(6 * 0.65, 3 * 0.65))
    plan = decide(PlanContext(_graph(u), belief_at(u, here), goal), ARGMAX)
    assert _cell_of(cells, plan.target_place_id) == (1, 3)


def test_goal_reached_is_done_without_a_move():
    cells = _two_routes()
    u = lattice_map(cells, diagonal=False)
    here = list(cells).index((6, 0))
    plan = decide(PlanContext(_graph(u), belief_at(u, here), Goal("reach", view_id=9)), ARGMAX)
    assert plan.done and plan.mode is PlannerMode.GOAL and not plan.waypoints


def test_unknown_goal_view_explores():
    cells = {(i, 0): (i < 3, i if i < 3 else -1) for i in range(6)}
    u = lattice_map(cells, diagonal=False)
    plan = decide(PlanContext(_graph(u), belief_at(u, 1), Goal("reach", view_id=42)), ARGMAX)
    assert plan.mode is PlannerMode.EXPLORE and not plan.done
    assert _cell_of(cells, plan.target_place_id) == (2, 0)


def test_the_stop_rule_fires_when_nothing_is_left():
    cells = {(i, j): (True, (i + j) % 3) for i in range(4) for j in range(3)}
    u = lattice_map(cells)
    plan = decide(PlanContext(_graph(u), belief_at(u, 0), Goal("explore")), ARGMAX)
    assert plan.done and plan.mode is PlannerMode.EXPLORE
    assert plan.diagnostics.stage is DecisionStage.EXPLORE_COMPLETE and not plan.waypoints


def test_the_stop_rule_ignores_unreachable_novelty():
    cells = {(i, 0): (True, i) for i in range(3)}
    cells[(10, 0)] = (False, -1)
    u = lattice_map(cells, diagonal=False)
    plan = decide(PlanContext(_graph(u), belief_at(u, 0), Goal("explore")), ARGMAX)
    assert plan.done


def test_relocalisation_picks_the_disambiguating_action():
    # Two look-alike places (view 1); east of A is view 2, east of B is view 3; north of both is view 4.
    cells = {(0, 0): (True, 1), (1, 0): (True, 2), (0, 1): (True, 4),
             (5, 0): (True, 1), (6, 0): (True, 3), (5, 1): (True, 4)}
    u = lattice_map(cells, diagonal=False)
    b = belief_at(u, 0, localised=False, top=[(0, 0.5), (3, 0.5)])
    plan = decide(PlanContext(_graph(u), b, Goal("explore")), ARGMAX)
    assert plan.mode is PlannerMode.RELOCALISE
    assert plan.action == sector_of(1, 0)
    best = max(plan.candidates, key=lambda c: c.info_gain)
    assert best.info_gain == pytest.approx(math.log(2), abs=0.2)


def test_a_relocalising_move_is_one_step_from_where_the_robot_believes_it_is():
    # the believed pose sits at B while the likeliest place is A: the move must not drive to the
    # place east of A (3 m away), only one step east
    cells = {(0, 0): (True, 1), (1, 0): (True, 2), (0, 1): (True, 4),
             (5, 0): (True, 1), (6, 0): (True, 3), (5, 1): (True, 4)}
    u = lattice_map(cells, diagonal=False)
    b = belief_at(u, 0, localised=False, top=[(0, 0.5), (3, 0.5)])
    b = b.model_copy(update={"believed": b.believed.model_copy(update={"x_m": 5 * 0.65})})
    plan = decide(PlanContext(_graph(u), b, Goal("explore")), ARGMAX)
    assert plan.mode is PlannerMode.RELOCALISE
    (w,) = plan.waypoints
    assert math.hypot(w.x_m - b.believed.x_m, w.y_m - b.believed.y_m) <= 0.65 + 1e-9


def test_no_relocalisation_while_the_hypotheses_are_neighbours():
    # the same look-alike map, but the posterior is split between A and the place just east of it
    # (0.65 m apart): the robot knows where it is, it goes on with its mission
    cells = {(0, 0): (True, 1), (1, 0): (True, 2), (0, 1): (True, 4),
             (5, 0): (True, 1), (6, 0): (True, 3), (5, 1): (True, 4)}
    u = lattice_map(cells, diagonal=False)
    b = belief_at(u, 0, localised=False, top=[(0, 0.55), (1, 0.45)])
    assert decide(PlanContext(_graph(u), b, Goal("explore")), ARGMAX).mode is not PlannerMode.RELOCALISE


def test_current_place_not_in_map_stays():
    cells = {(0, 0): (True, 1)}
    u = lattice_map(cells)
    b = belief_at(u, 0).model_copy(update={"current_place_id": 7})
    plan = decide(PlanContext(_graph(u), b, Goal("explore")), ARGMAX)
    assert plan.action == ACTIONS - 1 and plan.waypoints


def test_a_goal_behind_a_doubtful_transition_is_still_driven_to():
    # the only way on is a transition of p = 0.15, below the confident 0.2: the goal field is cut
    # there, so the planner routes over the doubtful transitions exploration uses (it used to
    # STAY forever with every value at -500)
    cells = {(i, 0): (True, 9 if i == 6 else i % 4) for i in range(0, 7)}
    start = list(cells).index((0, 0))
    u = lattice_map(cells, diagonal=False, blocked={(start, sector_of(1, 0)): 0.85})
    plan = decide(PlanContext(_graph(u), belief_at(u, start), Goal("reach", view_id=9)), ARGMAX)
    assert plan.mode is PlannerMode.GOAL and not plan.done
    assert _cell_of(cells, plan.target_place_id) == (1, 0)
    assert plan.waypoints


def test_a_goal_no_known_transition_leads_to_is_looked_for_by_exploring():
    cells = {(i, 0): (i < 3 or i == 6, 9 if i == 6 else (-1 if 3 <= i < 6 else i % 4)) for i in range(0, 7)}
    start = list(cells).index((0, 0))
    gap = list(cells).index((2, 0))
    u = lattice_map(cells, diagonal=False, blocked={(gap, sector_of(1, 0)): 1.0})
    plan = decide(PlanContext(_graph(u), belief_at(u, start), Goal("reach", view_id=9)), ARGMAX)
    assert plan.action != ACTIONS - 1 or plan.done  # never a STAY that waits for ever
    # nothing reachable is left to explore, so rather than "goal not found" the robot drives to the
    # goal's place, 3.9 m away beyond the gap (ISLAND_EXIT_BEFORE_DONE_M)
    assert not plan.done and plan.diagnostics.stage is DecisionStage.ISLAND_EXIT
    assert _cell_of(cells, plan.target_place_id) == (6, 0)


def test_a_robot_whose_place_leads_nowhere_drives_to_the_next_known_place():
    # every sector of the start place is BLOCKED (it stood against a rack): no path leads to the goal,
    # the planner drives straight to the nearest visited place instead of giving up
    cells = {(i, 0): (True, 9 if i == 5 else i % 4) for i in range(0, 6)}
    blocked = {(0, a): 1.0 for a in range(ACTIONS - 1)}
    u = lattice_map(cells, diagonal=False, blocked=blocked)
    plan = decide(PlanContext(_graph(u), belief_at(u, 0), Goal("reach", view_id=9)), ARGMAX)
    assert not plan.done and _cell_of(cells, plan.target_place_id) == (1, 0)
    assert plan.action == sector_of(1, 0) and plan.diagnostics.stage is DecisionStage.ISLAND_EXIT
    assert sum(c.probability for c in plan.candidates) == pytest.approx(1.0)  # a decision like any other


def test_an_exploration_leaves_an_island_whose_nearest_way_out_is_metres_away_rather_than_end():
    # the robot's room (places 0-2) lost its way out: the move through the door failed and learned
    # BLOCKED, the places beyond are hypothetical, and the nearest visited place outside is 2.6 m away
    # (measured on a generated house: 3.7 m, and the run ended "complete" at 80 % of the ceiling)
    cells = {(i, 0): (i < 3 or i >= 6, 9 if i == 7 else (-1 if 3 <= i < 6 else i % 4)) for i in range(8)}
    ids = list(cells)
    door = ids.index((2, 0))
    blocked = {(door, sector_of(1, 0)): 1.0, (ids.index((3, 0)), sector_of(-1, 0)): 1.0}
    u = lattice_map(cells, diagonal=False, blocked=blocked)
    plan = decide(PlanContext(_graph(u), belief_at(u, door), Goal("explore")), ARGMAX)
    assert not plan.done and plan.diagnostics.stage is DecisionStage.ISLAND_EXIT
    assert _cell_of(cells, plan.target_place_id) == (6, 0)
    assert plan.diagnostics.path_length_m == pytest.approx(4 * STEP_M)
