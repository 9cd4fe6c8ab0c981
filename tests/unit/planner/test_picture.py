"""The belief over the places a goal picture shows: hypotheses, verification by a fresh look, rejection."""

import math

import pytest

from schemas.belief import PlaceInfo
from schemas.perception import LookCandidate, ViewMatch
from schemas.planner import DecisionStage
from services.planner.config import PictureConfig
from services.planner.graph import PlaceGraph
from services.planner.picture import (
    PictureGoal,
    goal_scores,
    hypotheses,
    posterior_of,
    search_bonus,
    spot_estimate,
    update,
)
from tests.unit.planner.maps import lattice_map

CFG = PictureConfig()


def _graph(n=12, visited=lambda i: True):
    u = lattice_map({(i, 0): (visited(i), i) for i in range(n)}, diagonal=False)
    g = PlaceGraph(u.action_count, step_m=0.65)
    g.apply_update(u)
    return g


def _match(candidates, here=None):
    def c(place, p, step=0):
        return LookCandidate(place_id=place, view_id=-1, step=step, score=0.8, gap=0.1, probability=p)
    return ViewMatch(view_id=-1, match_score=0.8, view_count=1, look_count=20,
                     candidates=[c(p, q) for p, q in candidates],
                     here=None if here is None else c(-1, here[1], here[0]))


def test_nearby_candidates_are_one_hypothesis_and_distant_look_alikes_share_the_posterior():
    g = _graph()
    goal = PictureGoal(candidates=((1, 0.9), (2, 0.6), (10, 0.9)))
    groups = hypotheses(g, goal, CFG)
    assert [sorted(m) for _, m in groups] == [[1, 2], [10]]
    assert abs(posterior_of(groups, 1) - posterior_of(groups, 10)) < 1e-9 < posterior_of(groups, 1) < 0.5
    score = goal_scores(g, goal, CFG)
    assert score[1] == score[10] == 1.0 and 0.5 < score[2] < 1.0 and score[5] == 0.0


def test_two_look_alike_aisles_are_not_accepted_until_one_is_disproved():
    g = _graph()
    goal = PictureGoal(candidates=((1, 0.9), (10, 0.9)))
    # at place 1 the fresh look is as good as the stored one: the other aisle is as likely, no claim
    at_1 = update(goal, _match([(1, 0.9), (10, 0.9)], here=(5, 0.9)), g, place_id=1, step=5, localised=True,
                  config=CFG)
    assert at_1.accepted_place_id == -1 and 1 in at_1.checked
    assert goal_scores(g, at_1, CFG)[1] == 0.0 and goal_scores(g, at_1, CFG)[10] == 1.0, "on to the other aisle"
    # at place 10 the fresh look disproves it: dropped; place 1 is now the only hypothesis
    at_10 = update(at_1, _match([(1, 0.9), (10, 0.9)], here=(9, 0.05)), g, place_id=10, step=9, localised=True,
                   config=CFG)
    assert 10 in at_10.rejected and goal_scores(g, at_10, CFG)[1] == 1.0
    back = update(at_10, _match([(1, 0.9), (10, 0.9)], here=(14, 0.9)), g, place_id=1, step=14, localised=True,
                  config=CFG)
    assert back.accepted_place_id == 1 and back.accepted_step == 14 and back.posterior >= CFG.accept_probability


def test_a_fresh_look_counts_only_at_its_own_step_and_when_localised():
    g = _graph()
    goal = PictureGoal(candidates=((3, 0.95),))
    stale = update(goal, _match([(3, 0.95)], here=(4, 0.95)), g, place_id=3, step=5, localised=True, config=CFG)
    assert stale.accepted_place_id == -1 and not stale.checked
    lost = update(goal, _match([(3, 0.95)], here=(5, 0.95)), g, place_id=3, step=5, localised=False, config=CFG)
    assert lost.accepted_place_id == -1
    ok = update(goal, _match([(3, 0.95)], here=(5, 0.95)), g, place_id=3, step=5, localised=True, config=CFG)
    assert ok.accepted_place_id == 3


def test_the_search_looks_near_weak_candidates_from_unvisited_places():
    g = _graph(visited=lambda i: i < 6)
    goal = PictureGoal(candidates=((5, 0.3),))
    bonus = search_bonus(g, goal, CFG)
    assert bonus[6] > 0 and bonus[7] > 0 and bonus[5] == 0, "unvisited places near the candidate"
    assert 0 < bonus[11] < bonus[7], "elsewhere, an even share of 'no look shows the goal'"
    assert not bonus[:5].any(), "visited places are looked from already"


def _here(place, p, step, score=0.5, around=()):
    """The fresh look at ``place``; ``around``: ``(place, score)`` of other places' best looks."""
    here = LookCandidate(place_id=place, view_id=-1, step=step, score=score, gap=0.1, probability=p)
    others = [LookCandidate(place_id=q, view_id=-1, step=0, score=s, gap=0.0, probability=0.06) for q, s in around]
    return ViewMatch(view_id=-1, match_score=0.5, view_count=1, look_count=20,
                     candidates=[here, *others], here=here)


SLOPE = ((2, 0.2), (4, 0.25))
"""Place 2 scores lower than place 4: the spot is beyond place 3 toward place 4."""


def test_a_fresh_look_is_verified_wherever_it_is_taken():
    """A look on the way (at a place no candidate pointed to) that shows the goal ends the mission.

    Before, only a fresh look at a goal place was judged: exploring for a goal not seen yet, the
    place the robot just reached is never a goal place yet, so the look that saw it was ignored.
    """
    g = _graph()
    goal = PictureGoal(candidates=((10, 0.3),))
    match = ViewMatch(view_id=-1, match_score=0.9, view_count=1, look_count=20,
                      candidates=[LookCandidate(place_id=10, view_id=-1, step=0, score=0.3, gap=0.0, probability=0.3)],
                      here=LookCandidate(place_id=-1, view_id=-1, step=7, score=0.9, gap=0.4, probability=0.97))
    seen = update(goal, match, g, place_id=2, step=7, localised=True, config=CFG)
    assert seen.accepted_place_id == 2 and seen.accepted_step == 7


def test_a_promising_look_starts_a_local_search_toward_the_spot():
    g = _graph()
    goal = update(PictureGoal(), _here(3, 0.5, 4, score=0.3, around=SLOPE), g, place_id=3, step=4, localised=True,
                  config=CFG, xy=(3 * 0.65, 0.0))
    probe = goal.probe
    assert goal.accepted_place_id == -1 and probe is not None and probe.target is not None
    assert probe.left == CFG.refine_looks and probe.best_xy == (3 * 0.65, 0.0)
    assert 0 < math.dist(probe.target, probe.best_xy) <= CFG.refine_max_m + 1e-9
    assert probe.target[0] > probe.best_xy[0], "up the slope of the scores"
    alone = update(PictureGoal(), _here(3, 0.5, 4, score=0.3), g, place_id=3, step=4, localised=True, config=CFG,
                   xy=(1.95, 0.0))
    assert alone.probe is None and alone.probed, "one look says nothing of where the spot is: nothing to search"
    weak = update(PictureGoal(), _here(3, 0.2, 4), g, place_id=3, step=4, localised=True, config=CFG, xy=(1.95, 0.0))
    assert weak.probe is None, "a weak look starts no search"
    off = update(PictureGoal(), _here(3, 0.5, 4), g, place_id=3, step=4, localised=True,
                 config=CFG.model_copy(update={"refine_looks": 0}), xy=(1.95, 0.0))
    assert off.probe is None


def test_the_spot_is_where_the_model_of_the_score_fits_the_looks():
    spot = (0.4, -0.3)

    def score(x, y):
        return 0.17 + CFG.spot_rise * math.exp(-math.dist((x, y), spot) / CFG.spot_decay_m)

    samples = tuple((x, y, score(x, y)) for x, y in [(0.0, 0.0), (0.6, 0.0), (0.0, -0.6), (-0.6, 0.0), (0.6, -0.6)])
    x, y = spot_estimate(samples, (0.0, 0.0), CFG)
    assert math.dist((x, y), spot) <= 0.08
    assert spot_estimate((), (0.0, 0.0), CFG) is None


def test_a_local_search_climbs_to_the_spot_and_ends_when_the_spot_is_where_it_looked():
    """Looks that score by the model around a spot 0.5 m away: the search walks there and accepts."""
    g = _graph()
    spot = (2.0, 0.5)

    def look(xy, step):
        d = math.dist(xy, spot)
        s = 0.17 + CFG.spot_rise * math.exp(-d / CFG.spot_decay_m)
        p = 0.97 if d < 0.15 else (0.5 if d < 0.8 else 0.1)
        return _here(3, p, step, score=s)

    xy, goal = (2.0, 0.0), PictureGoal()
    for step in range(4, 4 + CFG.refine_looks):
        goal = update(goal, look(xy, step), g, place_id=3, step=step, localised=True, config=CFG, xy=xy)
        if goal.accepted_place_id >= 0:
            break
        assert goal.probe is not None and goal.probe.target is not None
        xy = goal.probe.target  # the move ends where it aimed
    assert goal.accepted_place_id == 3 and math.dist(xy, spot) < 0.15 and step <= 7


def test_a_local_search_ends_at_a_point_it_cannot_reach_and_is_not_started_again_there():
    g = _graph()
    goal = update(PictureGoal(), _here(3, 0.5, 4, score=0.3, around=SLOPE), g, place_id=3, step=4, localised=True,
                  config=CFG, xy=(1.95, 0.0))
    assert goal.probe is not None
    for step in range(5, 5 + CFG.refine_looks + 1):
        if goal.probe is None:
            break
        goal = update(goal, _here(3, 0.5, step, score=0.3), g, place_id=3, step=step, localised=True, config=CFG,
                      xy=(1.95, 0.0))  # every move ends where it started (blocked)
    assert goal.probe is None and goal.probed and goal.accepted_place_id == -1
    again = update(goal, _here(3, 0.5, 30, score=0.3), g, place_id=3, step=30, localised=True, config=CFG,
                   xy=(2.0, 0.1))
    assert again.probe is None, "no second search where one ended"


def test_a_look_that_cannot_be_placed_costs_the_search_a_look():
    g = _graph()
    goal = update(PictureGoal(), _here(3, 0.5, 4, score=0.3, around=SLOPE), g, place_id=3, step=4, localised=True,
                  config=CFG, xy=(1.95, 0.0))
    lost = update(goal, _here(3, 0.5, 5, score=0.9), g, place_id=3, step=5, localised=False, config=CFG,
                  xy=(9.0, 9.0))
    assert lost.probe is not None and lost.probe.left == goal.probe.left - 1
    assert lost.probe.samples == goal.probe.samples and lost.accepted_place_id == -1


def test_the_planner_drives_to_the_next_look_of_a_search_without_an_action():
    """GOAL_PROBE: one waypoint beyond the search's point by the move tolerance, no action (no transition)."""
    from services.planner.config import PlannerConfig
    from services.planner.core import decide
    from services.planner.plan import Goal, PlanContext
    from tests.unit.planner.maps import belief_at

    u = lattice_map({(i, 0): (True, i) for i in range(12)}, diagonal=False)
    g = PlaceGraph(u.action_count, step_m=0.65)
    g.apply_update(u)
    belief = belief_at(u, 3, step=4)
    xy = (belief.believed.x_m, belief.believed.y_m)
    seen = update(PictureGoal(), _here(3, 0.5, 4, score=0.3, around=SLOPE), g, place_id=3, step=4, localised=True,
                  config=CFG, xy=xy)
    assert seen.probe is not None and seen.probe.target is not None
    config = PlannerConfig()
    plan = decide(PlanContext(g, belief, Goal("reach", picture=seen)), config)
    assert plan.diagnostics is not None and plan.diagnostics.stage is DecisionStage.GOAL_PROBE
    assert plan.action == -1 and len(plan.waypoints) == 1 and not plan.done
    w = plan.waypoints[0]
    aimed = math.dist(xy, seen.probe.target)
    assert math.dist(xy, (w.x_m, w.y_m)) == pytest.approx(aimed + config.move_tolerance_m)


def test_an_accepted_look_is_confirmed_by_looking_closer_and_the_mission_ends_at_the_best_look():
    """A look at the acceptance level ends the mission only where the search finds nothing better.

    warehouse_small after two steps: looks 0.5-0.8 m from the spot passed 0.8, the robot lost its
    localisation searching, and the mission ended at a worse look 1.1 m away (a false reach).
    """
    g = _graph()
    best = (1.95, 0.0)
    rising = ((2, 0.3), (4, 0.55))  # the spot may lie between places 3 and 4
    goal = update(PictureGoal(), _here(3, 0.95, 4, score=0.6, around=rising), g, place_id=3, step=4, localised=True,
                  config=CFG, xy=best)
    assert goal.accepted_place_id == -1 and goal.probe is not None and goal.probe.held == best
    step = 5
    while goal.probe is not None and not goal.probe.returning and step < 40:
        xy = goal.probe.target
        assert xy is not None
        worse = _here(3, 0.85 if step == 5 else 0.1, step, score=0.3)  # the first one passes 0.8, but scores less
        goal = update(goal, worse, g, place_id=3, step=step, localised=True, config=CFG, xy=xy)
        assert goal.accepted_place_id == -1, "a worse look does not end the mission"
        step += 1
    assert goal.probe is not None and goal.probe.returning and goal.probe.target == best
    peak = update(PictureGoal(), _here(3, 0.95, 4, score=0.6, around=SLOPE), g, place_id=3, step=4, localised=True,
                  config=CFG, xy=best)
    assert peak.accepted_place_id == 3, "where the scores around say the spot is here, the look ends the mission"
    back = update(goal, _here(3, 0.93, step, score=0.6), g, place_id=3, step=step, localised=True, config=CFG, xy=best)
    assert back.accepted_place_id == 3 and back.probe is None


def test_no_search_bonus_is_left_where_a_fresh_look_was_taken():
    """A place the belief never marked visited, 0.1 m from where the robot looked, is looked from.

    Without this its bonus pulled the robot back whenever it stepped away, and the planner never
    drives to a place that close (``STANDING_M``): on warehouse_large a front picture's search went
    back and forth between two places for 56 of its 100 decisions.
    """
    u = lattice_map({(i, 0): (i < 6, i) for i in range(12)}, diagonal=False)
    five = next(p for p in u.places if p.place_id == 5)
    beside = PlaceInfo(place_id=12, x_m=five.x_m + 0.1, y_m=five.y_m, visited=False, view_id=-1,
                       view_confidence=0.0)
    g = PlaceGraph(u.action_count, step_m=0.65)
    g.apply_update(u.model_copy(update={"places": [*u.places, beside]}))
    goal = PictureGoal()
    before = search_bonus(g, goal, CFG)
    assert before[g.index_of(12)] > 0 and before[g.index_of(7)] > 0
    seen = update(goal, _match([], here=(8, 0.1)), g, place_id=5, step=8, localised=True, config=CFG,
                  xy=(five.x_m, five.y_m))
    assert seen.looked == ((five.x_m, five.y_m),)
    after = search_bonus(g, seen, CFG)
    assert after[g.index_of(12)] == 0.0, "its look is the one the robot took 0.1 m away"
    assert after[g.index_of(7)] == pytest.approx(before[g.index_of(7)]), "places farther keep their bonus"
    lost = update(goal, _match([], here=(8, 0.1)), g, place_id=5, step=8, localised=False, config=CFG,
                  xy=(five.x_m, five.y_m))
    assert lost.looked == (), "a look the belief cannot place marks nothing"
