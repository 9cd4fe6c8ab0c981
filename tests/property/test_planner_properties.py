"""Planner properties: the chosen action is in the action set; same seed and inputs, same decision.

The first test plans on hand-built lattice maps without novelty; the last on the belief's map built
from real lidar scans (``tests/lidar_run.py``), where exploring takes the path-policy stage.
"""

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from schemas.planner import DecisionStage
from services.planner.config import PlannerConfig
from services.planner.core import decide
from services.planner.efe import novelty_known
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, PlanContext
from tests.lidar_run import LIDAR_SETTINGS, LidarRun
from tests.unit.planner.maps import ACTIONS, belief_at, lattice_map

cells_st = st.dictionaries(
    st.tuples(st.integers(0, 5), st.integers(0, 3)), st.tuples(st.booleans(), st.integers(0, 4)),
    min_size=1, max_size=20)


def _fix(cells):
    return {c: (v, view if v else -1) for c, (v, view) in cells.items()}


@given(cells=cells_st, data=st.data(), reach=st.booleans(), seed=st.integers(0, 5), step=st.integers(0, 50),
       p_move=st.floats(0.05, 1.0), localised=st.booleans())
def test_action_in_set_and_deterministic(cells, data, reach, seed, step, p_move, localised):
    cells = _fix(cells)
    u = lattice_map(cells, p_move=p_move)
    here = data.draw(st.integers(0, len(cells) - 1))
    other = (here + 1) % len(cells)
    top = [(here, 0.6), (other, 0.4)] if other != here else None
    belief = belief_at(u, here, step=step, localised=localised, top=top)
    goal = Goal("reach", view_id=data.draw(st.integers(0, 4))) if reach else Goal("explore")
    config = PlannerConfig(seed=seed)

    def run():
        g = PlaceGraph(ACTIONS)
        g.apply_update(u)
        return decide(PlanContext(g, belief, goal), config)

    a, b = run(), run()
    assert a == b
    assert a.diagnostics is not None  # every decision says, as data, which stage made it
    if not a.done:
        assert 0 <= a.action < ACTIONS
        assert a.waypoints
        assert all(0 <= c.action < ACTIONS for c in a.candidates)
        assert abs(sum(c.probability for c in a.candidates) - 1.0) < 1e-6
    else:
        assert not a.waypoints


# --- with lidar novelty: the belief's map from real scans, through the path-policy stage ------------------

PATH_STAGES = {DecisionStage.EXPLORE_PATH, DecisionStage.EXPLORE_COMPLETE}
LOST_STAGES = PATH_STAGES | {DecisionStage.RELOCALISE}  # nearly localised: explore on

# before the checked decision: up to three moves, each a sector (0..11) or the planner's own (-1)
lidar_runs = st.tuples(st.integers(0, 4), st.integers(0, 3), st.lists(st.integers(-1, 11), max_size=3))


def check_path_decision(plan, graph, localised=True):
    """An exploration decision on a map with lidar novelty: the path-policy stage (or re-localising
    when lost), a valid action."""
    assert plan.diagnostics is not None and plan.diagnostics.stage in (PATH_STAGES if localised else LOST_STAGES), \
        plan.reason
    if plan.diagnostics.stage is DecisionStage.RELOCALISE:
        assert 0 <= plan.action < graph.action_count and plan.waypoints
        return
    if plan.done:
        assert not plan.waypoints and plan.diagnostics.stage is DecisionStage.EXPLORE_COMPLETE
        return
    assert 0 <= plan.action < graph.action_count and plan.action != graph.stay_action
    assert len(plan.waypoints) == 1 and graph.has_place(plan.target_place_id)
    assert graph.has_place(plan.diagnostics.goal_place_id) and plan.goal_place_id == plan.diagnostics.goal_place_id
    assert plan.diagnostics.info_gain_nats is not None and plan.diagnostics.info_gain_nats > 0
    assert plan.diagnostics.path_steps is not None and plan.diagnostics.path_steps > 0
    assert all(0 <= c.action < graph.action_count for c in plan.candidates)
    assert abs(sum(c.probability for c in plan.candidates) - 1.0) < 1e-6


@LIDAR_SETTINGS
@given(lidar_runs)
@example((4, 0, [9, 2, 3]))  # the belief is lost after these moves: the planner re-localises
def test_with_lidar_novelty_exploration_takes_the_path_policy_stage_deterministically(case):
    start, seed, moves = case
    run = LidarRun.start(start_index=start, seed=seed)
    for move in moves:
        if move < 0:
            run.explore(1)
        else:
            run.believe(run.move_and_observe(run.sector_move(move)))
    ctx = run.context()
    assert novelty_known(ctx.graph), "the snapshot carries the belief's lidar novelty"
    assert any((p.novelty_m2 or 0.0) > 0 for p in run.snapshot().places)
    one = decide(ctx, PlannerConfig())
    two = decide(run.context(), PlannerConfig())  # a fresh graph from the same snapshot
    assert one == two
    check_path_decision(one, ctx.graph, ctx.belief.localised)
    for plan, state in zip(run.decisions, run.decided_on, strict=True):  # the planner's own moves on the way
        assert plan.diagnostics is not None
        assert plan.diagnostics.stage in (PATH_STAGES if state.localised else LOST_STAGES), plan.reason


@pytest.mark.parametrize("start", range(5))
def test_the_first_decision_on_a_lidar_map_is_a_path_policy(start):
    run = LidarRun.start(start_index=start, seed=start)
    ctx = run.context()
    assert ctx.belief.localised
    plan = decide(ctx, PlannerConfig())
    assert plan.diagnostics is not None and plan.diagnostics.stage is DecisionStage.EXPLORE_PATH
    check_path_decision(plan, ctx.graph)
