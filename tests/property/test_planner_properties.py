"""Planner properties: the chosen action is in the action set; same seed and inputs, same decision."""

from hypothesis import given
from hypothesis import strategies as st

from services.planner.config import PlannerConfig
from services.planner.core import decide
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, PlanContext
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
