"""Lidar novelty in the planner: information gain per metre, commitment and the stop rule."""

import numpy as np

from schemas.belief import MapUpdate
from schemas.planner import DecisionStage
from services.planner import goal_field
from services.planner.config import PlannerConfig
from services.planner.core import decide
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, PlanContext
from tests.unit.planner.maps import ACTIONS, belief_at, lattice_map, sector_of

CFG = PlannerConfig()


def _with_novelty(update: MapUpdate, novelty: dict[int, float]) -> PlaceGraph:
    places = [p.model_copy(update={"novelty_m2": novelty.get(p.place_id, 0.0)}) for p in update.places]
    g = PlaceGraph(ACTIONS)
    g.apply_update(update.model_copy(update={"places": places}))
    return g


def _corridor(length: int = 9):
    cells = {(i, 0): (i == 0, 0 if i == 0 else -1) for i in range(-length, length + 1)}
    return cells, lattice_map(cells)


def test_the_planner_prefers_the_place_revealing_more_per_metre():
    cells, u = _corridor()
    here = list(cells).index((0, 0))
    near_small = list(cells).index((2, 0))  # 2 steps east: 6 m²
    far_big = list(cells).index((-8, 0))  # 8 steps west: 8 m², far less per metre
    g = _with_novelty(u, {near_small: 6.0, far_big: 8.0})
    plan = decide(PlanContext(g, belief_at(u, here), Goal("explore")), CFG)
    assert not plan.done
    assert list(cells)[plan.target_place_id][0] == 1
    assert plan.goal_place_id == near_small


def test_a_much_larger_unseen_area_is_worth_the_detour():
    cells, u = _corridor()
    here = list(cells).index((0, 0))
    near_small = list(cells).index((2, 0))
    far_big = list(cells).index((-8, 0))
    g = _with_novelty(u, {near_small: 2.0, far_big: 60.0})
    plan = decide(PlanContext(g, belief_at(u, here), Goal("explore")), CFG)
    assert list(cells)[plan.target_place_id][0] == -1
    assert plan.goal_place_id == far_big


def test_the_previous_goal_wins_a_near_tie():
    cells, u = _corridor()
    here = list(cells).index((0, 0))
    east, west = list(cells).index((3, 0)), list(cells).index((-3, 0))
    g = _with_novelty(u, {east: 10.0, west: 10.5})
    plan = decide(PlanContext(g, belief_at(u, here), Goal("explore"), previous_goal_place_id=east), CFG)
    assert plan.goal_place_id == east
    assert list(cells)[plan.target_place_id][0] == 1


def test_exploration_stops_when_everything_is_seen():
    cells, u = _corridor()
    g = _with_novelty(u, {})  # every place carries novelty 0 m²: only views would be new
    plan = decide(PlanContext(g, belief_at(u, list(cells).index((0, 0))), Goal("explore")), CFG)
    assert plan.done and plan.diagnostics.stage is DecisionStage.EXPLORE_COMPLETE


def test_best_gain_field_is_gain_minus_travel_cost():
    cells, u = _corridor(3)
    g = _with_novelty(u, {})
    cg = goal_field.confident_graph(g, min_probability=0.2)
    gain = [0.0] * g.size
    target = list(cells).index((3, 0))
    gain[target] = 5.0
    v = goal_field.best_gain_field(cg, np.array(gain), cost_per_step=0.5)
    step_cost = 1.0 - np.log(0.9)
    assert v[target] == 5.0 or abs(v[target] - 5.0) < 1e-6
    assert abs(v[list(cells).index((0, 0))] - (5.0 - 0.5 * 3 * step_cost)) < 1e-6


def test_the_stop_rule_does_not_fire_while_a_doubtful_frontier_place_reveals_more_than_a_square_metre():
    cells = {(0, 0): (True, 0), (1, 0): (False, -1)}
    u = lattice_map(cells, blocked={(0, 0): 0.85}, diagonal=False)  # the only way there: p = 0.15 < 0.2
    g = _with_novelty(u, {1: 1.2})
    plan = decide(PlanContext(g, belief_at(u, 0), Goal("explore")), CFG)
    assert not plan.done
    assert plan.goal_place_id == 1 and plan.target_place_id == 1


def test_a_place_below_the_stop_bound_is_not_a_target_even_next_door():
    cells, u = _corridor()
    here = list(cells).index((0, 0))
    next_door = list(cells).index((1, 0))
    far = list(cells).index((-8, 0))
    g = _with_novelty(u, {next_door: 0.3, far: 12.0})  # 0.08 nats with the view term (< 0.1) next door
    plan = decide(PlanContext(g, belief_at(u, here), Goal("explore")), CFG)
    assert plan.goal_place_id == far
    assert list(cells)[plan.target_place_id][0] == -1


def test_a_novelty_far_beyond_the_search_horizon_is_approached_step_by_step():
    # 30 steps west along a corridor: far beyond mcts.max_depth, the path policy still heads there
    cells, u = _corridor(length=30)
    index = {c: i for i, c in enumerate(cells)}
    g = _with_novelty(u, {index[(-30, 0)]: 80.0})
    for x in (0, -1, -2, -15):
        plan = decide(PlanContext(g, belief_at(u, index[(x, 0)]), Goal("explore")), CFG)
        assert not plan.done
        assert plan.goal_place_id == index[(-30, 0)]
        assert plan.target_place_id == index[(x - 1, 0)], x  # the first hop of the path
        assert len(plan.waypoints) == 1 and plan.action >= 0  # a sector move: its transition is learned
        assert plan.diagnostics.stage is DecisionStage.EXPLORE_PATH


def test_exploration_ends_when_what_is_left_is_not_worth_the_way_there():
    cells, u = _corridor(length=30)
    index = {c: i for i, c in enumerate(cells)}
    here = belief_at(u, index[(0, 0)])
    # 2 m² (0.4 nats) 25 steps away: worth less than 0.1 nats per step of the way
    far_scrap = _with_novelty(u, {index[(-25, 0)]: 2.0})
    plan = decide(PlanContext(far_scrap, here, Goal("explore")), CFG)
    assert plan.done and plan.diagnostics.stage is DecisionStage.EXPLORE_COMPLETE
    assert plan.diagnostics.value_nats <= 0  # no place is worth the way
    # the same scrap 2 steps away is worth it, and with no stop rate so is the far one
    assert not decide(PlanContext(_with_novelty(u, {index[(-2, 0)]: 2.0}), here, Goal("explore")), CFG).done
    patient = CFG.model_copy(update={"efe": CFG.efe.model_copy(update={"explore_stop_cost_nats": 0.0})})
    assert decide(PlanContext(far_scrap, here, Goal("explore")), patient).goal_place_id == index[(-25, 0)]


def test_without_path_policies_the_tree_search_chooses_the_move():
    cells, u = _corridor()
    index = {c: i for i, c in enumerate(cells)}
    g = _with_novelty(u, {index[(-3, 0)]: 20.0})
    tree = CFG.model_copy(update={"efe": CFG.efe.model_copy(update={"explore_by_path": False})})
    plan = decide(PlanContext(g, belief_at(u, index[(0, 0)]), Goal("explore")), tree)
    assert plan.diagnostics.stage is DecisionStage.TREE_SEARCH and plan.diagnostics.simulations > 0
    assert list(cells)[plan.target_place_id][0] == -1


def test_a_first_hop_where_the_robot_already_stands_is_skipped():
    """The robot's place is 0 but it stands on place 1: a move to place 1 would end at once, again and again.

    Measured in a generated house: 1,200 decisions of the same 0 m move. The waypoint is the next hop.
    """
    cells, u = _corridor()
    index = {c: i for i, c in enumerate(cells)}
    g = _with_novelty(u, {index[(5, 0)]: 20.0})
    belief = belief_at(u, index[(0, 0)])
    on_first = belief.model_copy(update={"believed": belief.believed.model_copy(update={"x_m": 0.6})})
    plan = decide(PlanContext(g, on_first, Goal("explore")), CFG)
    assert plan.diagnostics.stage is DecisionStage.EXPLORE_PATH
    assert plan.target_place_id == index[(2, 0)] and plan.waypoints[0].x_m > 1.0
    plan = decide(PlanContext(g, belief, Goal("explore")), CFG)
    assert plan.target_place_id == index[(1, 0)], "from its own place the first hop is kept"


def test_a_goal_where_the_robot_already_stands_is_no_goal():
    """The only gain is at place 1 and the robot stands on it (its place is 0): no move of 0 m is asked for.

    Measured in CI on warehouse_mini (a picture search): 340 decisions of 0 m toward a place 0.07 m away.
    """
    cells, u = _corridor()
    index = {c: i for i, c in enumerate(cells)}
    g = _with_novelty(u, {index[(1, 0)]: 5.0})
    belief = belief_at(u, index[(0, 0)])
    on_it = belief.model_copy(update={"believed": belief.believed.model_copy(update={"x_m": 0.6})})
    plan = decide(PlanContext(g, on_it, Goal("explore")), CFG)
    assert plan.done and plan.diagnostics.stage is DecisionStage.EXPLORE_COMPLETE
    plan = decide(PlanContext(g, belief, Goal("explore")), CFG)
    assert not plan.done and plan.target_place_id == index[(1, 0)], "from its own place it goes"


def test_what_is_left_only_beyond_a_doubtful_transition_is_explored_rather_than_called_complete():
    # the move east from (1, 0) failed often (2 % left of its probability, below the exploration
    # floor of 5 %) and the only unseen area lies beyond it: measured on a generated office, the run
    # ended "complete" at 96 % of the coverage ceiling with rooms unseen 2 m away
    cells, _ = _corridor(4)
    ids = list(cells)
    u = lattice_map(cells, blocked={(ids.index((1, 0)), sector_of(1, 0)): 0.98})
    beyond = ids.index((3, 0))
    g = _with_novelty(u, {beyond: 10.0})
    plan = decide(PlanContext(g, belief_at(u, ids.index((0, 0))), Goal("explore")), CFG)
    assert not plan.done and plan.goal_place_id == beyond
    assert ids[plan.target_place_id][0] == 1
