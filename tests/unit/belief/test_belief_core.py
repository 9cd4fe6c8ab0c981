import math

import numpy as np
import pytest

from schemas.base import Pose2D
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from services.belief import core, expansion, learning
from services.belief.config import BeliefConfig, LearningRates
from services.belief.errors import ObservationError
from services.belief.graph import BLOCKED, MapEditor, PlaceMap, row_probabilities
from tests.unit.belief.synth import World, drive_to_place, heading_action

CFG = BeliefConfig(expansion_depth=2)  # the short chains these hand-built scenarios were designed for


def one_hot(place_id):
    return np.array([place_id]), np.array([1.0])


def two_places():
    ed = MapEditor(PlaceMap.empty(0.5))
    ed.add_place(0.0, 0.0, visited=True)
    ed.add_place(0.63, 0.17, visited=True)
    return ed


def learn(ed, status, cfg=CFG, *, to=1, target=1):
    learning.learn_transitions(ed, *one_hot(0), *one_hot(to), action=0, status=status, target_place_id=target,
                           config=cfg)


# --- learning-rate table (Table 1) and Eq. 2 ---------------------------------------------------------

def test_experienced_move_uses_the_paper_rates_forward_and_reverse():
    ed = two_places()
    learn(ed, MoveStatus.REACHED)
    assert ed.row(0, 0) == ((1, 7.0),)
    assert ed.row(1, 6) == ((0, 5.0),)


def test_reference_preset_uses_the_authors_code_rates():
    ed = two_places()
    learn(ed, MoveStatus.REACHED, BeliefConfig(learning="reference"))
    assert ed.row(0, 0) == ((1, 10.0),) and ed.row(1, 6) == ((0, 7.0),)


def test_failed_move_weakens_the_transition_strengthens_blocked_and_never_goes_negative():
    ed = two_places()
    ed.update_row(0, 0, 1, 10.0, max_targets=4, count_cap=60)
    ed.update_row(1, 6, 0, 3.0, max_targets=4, count_cap=60)
    learn(ed, MoveStatus.BLOCKED, to=0)
    assert dict(ed.row(0, 0)) == {1: pytest.approx(3.0), BLOCKED: pytest.approx(7.0)}
    assert dict(ed.row(1, 6)) == {BLOCKED: pytest.approx(5.0)}  # 3 - 5 floored at 0, dropped
    assert all(c >= 0 for _, c in ed.row(0, 0))


def test_posterior_weights_scale_the_update():
    ed = two_places()
    learning.learn_transitions(ed, np.array([0]), np.array([1.0]), np.array([1, 0]), np.array([0.6, 0.4]),
                           action=0, status=MoveStatus.REACHED, target_place_id=1, config=CFG)
    assert dict(ed.row(0, 0)) == {1: pytest.approx(7 * 0.6)}


def test_b_factor_multiplies_the_update_by_the_current_transition_probability():
    cfg = BeliefConfig(apply_b_factor=True)
    ed = two_places()
    b = learning.transition_probability((), 1, cfg)
    learn(ed, MoveStatus.REACHED, cfg)
    assert dict(ed.row(0, 0))[1] == pytest.approx(7 * b)
    assert b < 1


def test_cancelled_and_unknown_targets_do_not_fabricate_failures():
    ed = two_places()
    learn(ed, MoveStatus.TIMEOUT, to=0)
    assert ed.row(0, 0) == ()


def test_predicted_rates_from_lidar():
    ed = two_places()
    expansion.expand_sectors(ed, 0, 0.0, 0.0, np.full(12, 5.0), 1.0, BeliefConfig(expansion_depth=0))
    assert dict(ed.row(0, 0)) == {1: 5.0} and dict(ed.row(1, 6)) == {0: 3.0}
    blocked = np.full(12, 5.0)
    blocked[0] = 0.3
    ed.update_row(0, 0, 1, 1.0, max_targets=4, count_cap=60)  # now 6
    expansion.expand_sectors(ed, 0, 0.0, 0.0, blocked, 1.0, BeliefConfig(expansion_depth=0))
    assert dict(ed.row(0, 0)) == {1: pytest.approx(1.0), BLOCKED: pytest.approx(5.0)}
    assert dict(ed.row(1, 6)) == {BLOCKED: pytest.approx(3.0)}


# --- inference ---------------------------------------------------------------------------------------

def obs(step, view, *, dx=0.0, dy=0.0, action=0, status=MoveStatus.REACHED, target=-1, free=5.0, view_count=10):
    move = MoveResult(goal_id=step, status=status, action=action, target_place_id=target,
                      start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=dx, y_m=dy), believed_dx_m=dx,
                      believed_dy_m=dy, believed_dyaw_rad=0.0, distance_m=math.hypot(dx, dy), duration_s=1.0,
                      tick=step)
    return Observation(step=step, view_id=view, match_score=0.9, is_new_view=False, view_count=view_count,
                       sector_free_m=[free] * 12, odom=Pose2D(x_m=dx, y_m=dy), move=move, tick=step)


def seeded_belief(views):
    """Places on a line 0.65 m apart, visited, place k showing view k (5 counts), robot at place 0."""
    ed = MapEditor(PlaceMap.empty(0.5))
    for k, v in enumerate(views):
        ed.add_place(0.65 * k, 0.0, visited=True)
        ed.add_view(k, v, 5.0)
    return core.Belief(places=ed.freeze(), q_ids=np.array([0]), q_probs=np.array([1.0]), localised=True,
                       last_step=0, observations=1, view_count=len(views))


def test_vision_moves_the_belief_when_odometry_is_ambiguous():
    b = seeded_belief([0, 1, 2])
    halfway = dict(dx=0.33, action=0)
    to1, _ = core.step(b, obs(1, 1, **halfway), BeliefConfig(expansion_depth=0))
    to0, _ = core.step(b, obs(1, 0, **halfway), BeliefConfig(expansion_depth=0))
    assert to1.current_place_id == 1 and to0.current_place_id == 0


def test_posterior_is_normalised_and_confident_after_a_clean_move():
    b = seeded_belief([0, 1, 2])
    new, report = core.step(b, obs(1, 1, dx=0.65), CFG)
    assert new.q_probs.sum() == pytest.approx(1.0)
    assert new.current_place_id == 1 and new.localised and report.learned
    assert (new.believed_x_m, new.believed_y_m) == pytest.approx((0.65, 0.0))
    assert dict(new.places.row(0, 0))[1] > 0


def test_pose_pull_rule():
    b = seeded_belief([0, 1, 2])
    new, _ = core.step(b, obs(1, 1, dx=0.75), BeliefConfig(pose_pull_gain=0.5, expansion_depth=0))
    assert new.believed_x_m == pytest.approx(0.75 + 0.5 * (0.65 - 0.75))


def test_wrong_sector_count_is_an_observation_error():
    with pytest.raises(ObservationError, match="expected 12"):
        core.step(seeded_belief([0]), obs(1, 0).model_copy(update={"sector_free_m": [1.0] * 8}), CFG)


# --- scenarios on the synthetic world ----------------------------------------------------------------

def explore(world, belief, waypoints, steps, cfg=CFG, log=None):
    """Drive toward each waypoint in turn through the map's places (a stand-in planner)."""
    wp = 0
    for _ in range(steps):
        gx, gy = waypoints[wp % len(waypoints)]
        best, best_d = -1, math.inf
        here = belief.current_place_id
        for a in range(cfg.body.sector_count):
            for t, p, _c in row_probabilities(belief.places.row(here, a)):
                if t < 0 or p < 0.3:
                    continue
                d = math.dist(belief.places.xy[t], (gx, gy))
                if d < best_d:
                    best, best_d = t, d
        if best < 0:
            break
        belief, report = core.step(belief, drive_to_place(world, belief, best), cfg)
        if log is not None:
            log.append((belief, report, (world.x, world.y)))
        if math.dist((world.x, world.y), (gx, gy)) < 0.45:
            wp += 1
    return belief


def start(world, cfg=CFG):
    return core.step(core.initial_belief(cfg), world.observe(), cfg)[0]


def test_places_are_never_created_behind_walls():
    world = World(x0=-0.6, x1=3.0, y0=-0.6, y1=0.6)  # a corridor 1.2 m wide
    b = start(world)
    b = explore(world, b, [(2.5, 0.0)], 6)
    xy = b.places.xy
    assert np.all(np.abs(xy[:, 1]) <= 0.6 - 0.22 + 1e-6)
    assert np.all(xy[:, 0] >= -0.6 + 0.22 - 1e-6) and np.all(xy[:, 0] <= 3.0 - 0.22 + 1e-6)


def test_places_keep_the_influence_radius():
    world = World()
    b = explore(world, start(world), [(2, 2), (-2, 2), (-2, -2), (2, -2)], 25)
    xy = b.places.xy
    d = np.sqrt(((xy[:, None] - xy[None]) ** 2).sum(-1)) + np.eye(len(xy)) * 9
    assert d.min() >= CFG.influence_radius_m - 1e-9


def test_kidnapped_robot_relocalises_from_views_without_corrupting_the_map():
    world = World()
    route = [(2, 2), (-2, 2), (-2, -2), (2, -2), (0, 0)]
    first = []
    b = explore(world, start(world), route * 2, 40, log=first)
    assert b.localised
    trues = [np.array(t) for _b, _r, t in first]
    here = trues[-1]
    i = next(k for k in range(1, len(trues) - 5) if np.linalg.norm(trues[k] - here) > 2.5)
    # teleport next to a known spot far away, then retrace the known route: odometry knows nothing
    world.x, world.y = trues[i - 1]
    log = []
    for j in range(i, i + 5):
        dx, dy = trues[j] - (world.x, world.y)
        before = b
        b, report = core.step(b, world.move(dx, dy, action=heading_action(dx, dy)), CFG)
        log.append((before, b, report, (world.x, world.y)))
    assert not log[0][1].localised, "the kidnap must be noticed at once"
    back = next(k for k, (_p, bel, _r, _t) in enumerate(log) if bel.localised)
    assert back <= 3
    for _prev, _bel, report, _true in log[:back]:
        assert not report.changed_rows and not report.changed_places  # frozen: the map is untouched
    _prev, bel, _r, true = log[back]
    assert math.dist((bel.believed_x_m, bel.believed_y_m), true) < 0.5
    assert math.dist(bel.places.xy[bel.current_place_id], true) < 0.5


def test_moved_box_blocks_the_covered_place_and_frees_the_old_spot():
    box_old = (0.0, 1.0, 0.25)
    world = World(boxes=[box_old])
    b = explore(world, start(world), [(2.0, -2.0), (0.0, 0.0)], 14)
    b, _ = core.step(b, drive_to_place(world, b, 0), CFG)
    home = b.current_place_id
    assert home == 0
    target = max((c, t) for t, c in b.places.row(home, 0) if t >= 0)[1]
    assert all(math.dist(xy, box_old[:2]) > 0.4 for xy in b.places.xy), "no place inside the old box"
    b, _ = core.step(b, drive_to_place(world, b, target), CFG)
    b, _ = core.step(b, drive_to_place(world, b, home), CFG)
    assert b.current_place_id == home
    before = b.places
    px, py = b.places.xy[target]
    world.boxes = [(float(px), float(py), 0.25)]  # the box now covers the target place
    for _ in range(3):
        b, _ = core.step(b, drive_to_place(world, b, target), CFG)
        assert b.current_place_id == home
        b, _ = core.step(b, drive_to_place(world, b, home), CFG)
    probs = {t: p for t, p, _ in row_probabilities(b.places.row(home, 0))}
    assert probs.get(BLOCKED, 0) > probs.get(target, 0)
    new = [p for p in range(before.place_count, b.places.place_count)]
    assert any(math.dist(b.places.xy[p], box_old[:2]) < CFG.influence_radius_m for p in new)
    far = [p for p in range(before.place_count) if math.dist(before.xy[p], before.xy[home]) > 1.8]
    assert far
    for p in far:
        assert b.places.rows[p] == before.rows[p] and b.places.view_counts[p] == before.view_counts[p]
    np.testing.assert_array_equal(b.places.xy[: before.place_count], before.xy)


def test_odometry_scale_drift_of_5_percent_keeps_the_map_consistent():
    world = World(odom_scale=1.05)
    route = [(2, 0), (2, 2), (-2, 2), (-2, -2), (2, -2), (2, 0)]
    log = []
    explore(world, start(world), route * 3, 90, log=log)
    assert len(log) > 60
    spots: dict[int, list[tuple[float, float]]] = {}
    for bel, _r, true in log:
        spots.setdefault(bel.current_place_id, []).append(true)
    means = {p: np.mean(v, axis=0) for p, v in spots.items()}
    ids = sorted(means)
    duplicates = sum(1 for i, p in enumerate(ids) for q in ids[i + 1:] if np.linalg.norm(means[p] - means[q]) < 0.25)
    # bound: at most 10 % of the visited places duplicate another one
    assert duplicates <= 0.1 * len(ids), (duplicates, len(ids))
    errors = [math.dist((bel.believed_x_m, bel.believed_y_m), true) for bel, _r, true in log]
    assert max(errors) < 0.6  # without correction 5 % of ~50 m of travel would be ~2.5 m


def test_learning_rates_validate_their_sign():
    with pytest.raises(ValueError):
        LearningRates(failed_forward=3.0)
    with pytest.raises(ValueError, match="unknown learning preset"):
        BeliefConfig(learning="fast")


def test_heading_action_helper():
    assert heading_action(1.0, 0.1) == 0
