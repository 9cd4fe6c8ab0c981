"""The belief over the places a goal picture shows: hypotheses, verification by a fresh look, rejection."""

from schemas.perception import LookCandidate, ViewMatch
from services.planner.config import PictureConfig
from services.planner.graph import PlaceGraph
from services.planner.picture import PictureGoal, goal_scores, hypotheses, posterior_of, search_bonus, update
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
    assert bonus[6] > 0 and bonus[7] > 0 and bonus[5] == 0, "only unvisited places near the candidate"
    assert bonus[11] == 0
