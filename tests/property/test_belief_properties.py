"""Properties of the belief core: normalised, finite, non-negative, deterministic, input untouched.

The first tests feed hand-made observations without a scan; the last ones real observations with
lidar scans from the simulator core (``tests/lidar_run.py``): visibility grid, frontiers, novelty.
"""

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from schemas.base import Pose2D
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from services.belief import core
from services.belief.config import BeliefConfig
from tests.lidar_run import LIDAR_SETTINGS, LidarRun

CFG = BeliefConfig()

moves = st.tuples(
    st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.integers(-1, 12), st.sampled_from(list(MoveStatus)),
    st.integers(-1, 30), st.integers(-1, 8), st.lists(st.floats(0.0, 8.0), min_size=12, max_size=12),
)


def make_obs(step, move):
    dx, dy, action, status, target, view, free = move
    result = MoveResult(goal_id=step, status=status, action=action, target_place_id=target,
                        start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=dx, y_m=dy), believed_dx_m=dx,
                        believed_dy_m=dy, believed_dyaw_rad=0.1 * dx, distance_m=math.hypot(dx, dy),
                        duration_s=1.0, tick=step)
    return Observation(step=step, view_id=view, match_score=0.5, is_new_view=False, view_count=max(view + 1, 3),
                       sector_free_m=free, odom=Pose2D(x_m=0, y_m=0, yaw_rad=0.1 * dx), move=result, tick=step)


def run(sequence):
    b = core.initial_belief(CFG)
    first = Observation(step=0, view_id=0, match_score=1.0, is_new_view=True, view_count=1,
                        sector_free_m=[2.0] * 12, odom=Pose2D(x_m=0, y_m=0), tick=0)
    beliefs = [core.step(b, first, CFG)[0]]
    for i, move in enumerate(sequence, start=1):
        beliefs.append(core.step(beliefs[-1], make_obs(i, move), CFG)[0])
    return beliefs


def fingerprint(b):
    return (b.places.xy.tobytes(), b.places.visited.tobytes(), b.places.rows, b.places.view_counts,
            b.q_ids.tobytes(), b.q_probs.tobytes(), b.believed_x_m, b.believed_y_m, b.localised)


@given(st.lists(moves, min_size=1, max_size=8))
def test_posterior_is_normalised_finite_and_counts_non_negative(sequence):
    for b in run(sequence):
        assert np.all(np.isfinite(b.q_probs)) and np.all(b.q_probs >= 0)
        assert abs(b.q_probs.sum() - 1.0) < 1e-9
        assert 0 <= b.current_place_id < b.places.place_count
        assert math.isfinite(b.believed_x_m) and math.isfinite(b.believed_y_m)
        for rows in b.places.rows:
            for row in rows.values():
                assert all(c >= 0 and math.isfinite(c) for _, c in row)
                assert len([t for t, _ in row if t >= 0]) <= CFG.max_targets


@given(st.lists(moves, min_size=1, max_size=6), moves)
def test_step_is_deterministic_and_never_mutates_its_input(sequence, last):
    b = run(sequence)[-1]
    before = fingerprint(b)
    obs = make_obs(len(sequence) + 1, last)
    one, r1 = core.step(b, obs, CFG)
    two, r2 = core.step(b, obs, CFG)
    assert fingerprint(b) == before
    assert fingerprint(one) == fingerprint(two) and r1 == r2


# --- with lidar: real observations from the simulator core, through the production explore path -------------


lidar_runs = st.tuples(st.integers(0, 4), st.integers(0, 3),
                       st.lists(st.integers(0, CFG.body.sector_count - 1), min_size=1, max_size=3))


def lidar_fingerprint(b):
    grid = b.grid
    return (fingerprint(b), b.believed_yaw_rad, b.last_odom, b.frontier_links, b.view_count,
            None if b.novelty_m2 is None else b.novelty_m2.tobytes(),
            None if grid is None else (grid.seen.tobytes(), grid.occ.tobytes(), grid.origin_x_m, grid.origin_y_m,
                                       grid.scans))


def check_map_invariants(b, config=CFG, *, created_from=0):
    """The posterior, the map's geometry and counts, and the novelty: what every step must leave true.

    ``created_from``: the place count before this step. A place is made on the grid of its step, so
    the spacing rule is checked for the places this step made, on this step's grid (a later sweep
    may show a way between two places that none of the earlier sweeps had seen).
    """
    assert np.all(np.isfinite(b.q_probs)) and np.all(b.q_probs >= 0)
    assert abs(b.q_probs.sum() - 1.0) < 1e-9
    assert 0 <= b.current_place_id < b.places.place_count
    xy = b.places.xy
    assert np.all(np.isfinite(xy))
    gaps = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    np.fill_diagonal(gaps, np.inf)
    # places closer than the influence radius must lie on two sides of something the body cannot pass
    # (a chain merges only places connected through passable cells: issue 12, ``chain_places``)
    close = np.argwhere(gaps < config.influence_radius_m - 1e-9)
    close = close[close.max(axis=1) >= created_from]
    if close.size and b.grid is not None:
        from services.belief.passage import passage

        ok = passage(b.grid, radius_m=config.body.radius_m)
        for i, j in close:
            assert not ok.clear((float(xy[i, 0]), float(xy[i, 1])), (float(xy[j, 0]), float(xy[j, 1]))), \
                "two places closer than the influence radius with a passable way between them"
    else:
        assert not close.size, "two places closer than the influence radius"
    for rows in b.places.rows:
        for row in rows.values():
            assert all(c >= 0 and math.isfinite(c) for _, c in row)
            assert all(-1 <= t < b.places.place_count for t, _ in row)
    nov = b.novelty_m2
    assert nov is not None and b.grid is not None, "a step with a scan estimates novelty"
    assert len(nov) <= b.places.place_count
    estimated = nov[np.isfinite(nov)]
    assert estimated.size > 0 and np.all(estimated >= 0)
    assert not np.isinf(nov).any()  # NaN means "not estimated yet", never infinity
    if b.localised:
        assert b.novelty_of(b.current_place_id) is not None


@LIDAR_SETTINGS
@given(lidar_runs)
def test_steps_with_scans_keep_the_posterior_the_map_and_the_novelty_valid(case):
    start, seed, actions = case
    run = LidarRun.start(start_index=start, seed=seed)
    check_map_invariants(run.belief)
    for action in actions:
        before = run.belief.places.place_count
        run.believe(run.move_and_observe(run.sector_move(action)))
        check_map_invariants(run.belief, created_from=before)
    assert all(o.scan is not None and len(o.sector_free_m) == CFG.body.sector_count for o in run.observations)


@LIDAR_SETTINGS
@given(lidar_runs)
def test_a_step_with_a_scan_is_deterministic_and_never_mutates_its_input(case):
    start, seed, actions = case
    run = LidarRun.start(start_index=start, seed=seed)
    for action in actions[:-1]:
        run.believe(run.move_and_observe(run.sector_move(action)))
    b = run.belief
    before = lidar_fingerprint(b)
    obs = run.move_and_observe(run.sector_move(actions[-1]))
    one, r1 = core.step(b, obs, CFG)
    two, r2 = core.step(b, obs, CFG)
    assert lidar_fingerprint(b) == before
    assert lidar_fingerprint(one) == lidar_fingerprint(two) and r1 == r2
    assert one.grid is not None and one.grid.scans == b.grid.scans + (1 if one.localised else 0)
