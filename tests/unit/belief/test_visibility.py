"""Visibility grid and expected novelty on tiny hand-built scenes."""

import math

import numpy as np
import pytest

from services.belief.novelty import expected_novelty, ray_fan
from services.belief.raycast import novelty_weights, screened_weights
from services.belief.visibility import VisibilityGrid, integrate_scan, match_scan

ANGLES = np.linspace(-math.pi, math.pi, 360, endpoint=False)


def _room_scan(x: float, y: float, half: float, door: bool = False) -> np.ndarray:
    """Ranges from (x, y) inside the square room |x|,|y| <= half (an open door on the east wall if asked)."""
    out = np.empty(len(ANGLES))
    for k, a in enumerate(ANGLES):
        c, s = math.cos(a), math.sin(a)
        tx = ((half if c > 0 else -half) - x) / c if abs(c) > 1e-9 else math.inf
        ty = ((half if s > 0 else -half) - y) / s if abs(s) > 1e-9 else math.inf
        r = min(tx, ty)
        if door and tx <= ty and c > 0 and abs(y + r * s) < 0.6:
            r = 12.0
        out[k] = min(r, 12.0)
    return out


def _grid_after(scans):
    g = VisibilityGrid.empty(0.0, 0.0, extent_m=40.0, cell_m=0.2)
    for x, y, ranges in scans:
        g = integrate_scan(g, ranges, ANGLES, x_m=x, y_m=y, yaw_rad=0.0, range_min_m=0.1, range_max_m=12.0)
    return g


def test_a_place_inside_a_seen_room_reveals_little_one_at_the_door_of_the_unseen_side_a_lot():
    g = _grid_after([(0.0, 0.0, _room_scan(0.0, 0.0, 3.0, door=True))])
    fan = ray_fan(12.0, rays=72, step_m=0.2)
    inside, door = expected_novelty(g, np.array([[-1.0, -1.0], [2.8, 0.0]]), fan)
    assert door > 20.0
    assert inside < door / 5  # only what shows through the door


def test_novelty_is_an_area_bounded_by_the_disc():
    g = VisibilityGrid.empty(0.0, 0.0, extent_m=40.0, cell_m=0.2)
    fan = ray_fan(3.0, rays=72, step_m=0.1)
    (v,) = expected_novelty(g, np.zeros((1, 2)), fan)
    assert abs(v - math.pi * 9.0) < 0.5


MATCH = {"range_max_m": 12.0, "max_shift_m": 0.2, "shift_step_m": 0.1, "max_turn_rad": 0.05,
         "turn_step_rad": 0.0125, "min_gain": 0.03}
TRUE_POSE = (0.5, -0.3, 0.0)
TOL_M = 0.06  # below the lattice step (0.1 m): the match must land on the right cell
TOL_RAD = 0.009  # below the turn step (0.0125 rad)
ERRORS = [  # believed - true (dx_m, dy_m, dyaw_rad), each far outside the tolerance
    (0.2, -0.2, 0.0),  # the largest shift tried, no turn
    (-0.15, 0.0, 0.0),  # off the lattice, one axis
    (0.2, 0.1, 0.0375),  # shift and turn
    (-0.17, 0.13, -0.03),  # off both lattices
    (0.0, 0.0, 0.05),  # turn only, the largest tried
]


def _zero_matcher(*_args, **_kwargs):
    return 0.0, 0.0, 0.0


def _residual(matcher, error):
    """Pose error left after correcting a believed pose that is ``error`` off the true one."""
    x, y, yaw = TRUE_POSE
    scan = _room_scan(x, y, 3.0, door=True)
    g = _grid_after([(x, y, scan)])
    ex, ey, eyaw = error
    dx, dy, dyaw = matcher(g, scan, ANGLES, x_m=x + ex, y_m=y + ey, yaw_rad=yaw + eyaw, **MATCH)
    return math.hypot(ex + dx, ey + dy), abs(eyaw + dyaw)


@pytest.mark.parametrize("error", ERRORS, ids=str)
def test_the_sweep_corrects_a_pose_error(error):
    err_m, err_rad = _residual(match_scan, error)
    assert err_m < TOL_M and err_rad < TOL_RAD


@pytest.mark.parametrize("error", ERRORS, ids=str)
def test_without_a_correction_every_case_is_out_of_tolerance(error):
    """The test above cannot pass with a matcher that returns zeros."""
    err_m, err_rad = _residual(_zero_matcher, error)
    assert err_m > 2 * TOL_M or err_rad > 4 * TOL_RAD


def test_a_right_pose_is_left_alone():
    assert _residual(match_scan, (0.0, 0.0, 0.0)) == (0.0, 0.0)


def test_a_sweep_beyond_the_grid_grows_it_and_keeps_every_cell():
    import numpy as np

    from services.belief.visibility import VisibilityGrid, grown_to_cover, integrate_scan

    grid = VisibilityGrid.empty(0.0, 0.0, extent_m=4.0, cell_m=0.2)
    angles = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    grid = integrate_scan(grid, np.full(90, 1.5), angles, x_m=0.0, y_m=0.0, yaw_rad=0.0, range_min_m=0.1,
                          range_max_m=3.0)
    assert grown_to_cover(grid, -1.0, -1.0, 1.0, 1.0, step_m=1.0) is grid
    big = grown_to_cover(grid, -1.0, -1.0, 5.3, 1.0, step_m=1.0)
    assert big.shape[0] == grid.shape[0] and big.shape[1] == grid.shape[1] + 17 + 5
    assert big.origin_x_m == grid.origin_x_m and big.origin_y_m == grid.origin_y_m
    np.testing.assert_array_equal(big.seen[:, : grid.shape[1]], grid.seen)
    np.testing.assert_array_equal(big.occ[:, : grid.shape[1]], grid.occ)
    left = grown_to_cover(grid, -2.5, -2.9, 1.0, 1.0, step_m=1.0)
    dx = round((grid.origin_x_m - left.origin_x_m) / 0.2)
    dy = round((grid.origin_y_m - left.origin_y_m) / 0.2)
    assert (dx, dy) == (3 + 5, 5 + 5)
    np.testing.assert_array_equal(left.seen[dy:dy + grid.shape[0], dx:dx + grid.shape[1]], grid.seen)
    assert left.opaque is not None and left.opaque.shape == left.shape


def _seen_fraction(grid: VisibilityGrid, x: float, y: float, r_lo: float, r_hi: float, *,
                   behind: bool | None = None) -> float:
    """The share of seen cells in the ring r_lo..r_hi around (x, y) (only x < sensor x if ``behind``)."""
    rows, cols = np.indices(grid.shape)
    cx = grid.origin_x_m + (cols + 0.5) * grid.cell_m
    cy = grid.origin_y_m + (rows + 0.5) * grid.cell_m
    d = np.hypot(cx - x, cy - y)
    ring = (d >= r_lo) & (d <= r_hi)
    if behind is not None:
        ring &= (cx < x) if behind else (cx > x)
    return float(grid.seen[ring].mean())


def test_a_sweep_sees_the_space_between_its_beams_as_the_simulators_coverage_does():
    """Beams 1 degree apart are 0.17 m apart at 10 m: with 0.05 m cells, most cells there lie between two
    beams. The polygon of the end points is what the sweep saw (the simulator's coverage counts the same);
    left unseen, those cells are frontiers in a room the robot has plainly seen."""
    grid = VisibilityGrid.empty(0.0, 0.0, extent_m=30.0, cell_m=0.05)
    grid = integrate_scan(grid, np.full(360, 10.5), ANGLES, x_m=0.0, y_m=0.0, yaw_rad=0.0, range_min_m=0.1,
                          range_max_m=12.0)
    assert _seen_fraction(grid, 0.0, 0.0, 6.0, 10.0) == 1.0
    assert _seen_fraction(grid, 0.0, 0.0, 11.0, 12.0) == 0.0, "nothing beyond the end points"
    assert not grid.occ[grid.seen].min() > 0 and (grid.occ > 0).sum() > 0


def test_a_fan_sweep_sees_nothing_behind_the_sensor():
    """A 270-degree lidar (the ``forward`` rig): the polygon closes at the sensor, not across its blind side."""
    angles = np.linspace(-0.75 * math.pi, 0.75 * math.pi, 270, endpoint=False)
    grid = VisibilityGrid.empty(0.0, 0.0, extent_m=30.0, cell_m=0.05)
    grid = integrate_scan(grid, np.full(270, 8.0), angles, x_m=0.0, y_m=0.0, yaw_rad=0.0, range_min_m=0.1,
                          range_max_m=12.0)
    assert _seen_fraction(grid, 0.0, 0.0, 4.0, 7.5, behind=False) == 1.0
    rows, cols = np.indices(grid.shape)
    cx = grid.origin_x_m + (cols + 0.5) * grid.cell_m
    cy = grid.origin_y_m + (rows + 0.5) * grid.cell_m
    blind = (cx < -0.5) & (np.abs(cy) < 0.5 * np.abs(cx)) & (np.hypot(cx, cy) < 7.5)
    assert not grid.seen[blind].any(), "the blind quarter behind the sensor stays unseen"


def _room_with_east_wall(*, hit_every: int = 1, door_cells: int = 0) -> VisibilityGrid:
    """A seen room (|x|, |y| <= 2 m, 0.05 m cells) with unknown space behind its east wall.

    The east wall is hit every ``hit_every`` cells only (a face grazed by the beams) or holds a door
    of ``door_cells`` cells in its middle.
    """
    g = VisibilityGrid.empty(0.0, 0.0, extent_m=20.0, cell_m=0.05)
    seen, occ = np.zeros(g.shape, dtype=bool), np.zeros(g.shape, dtype=np.int8)
    rows, cols, _ = g.cells(np.array([-2.0, 2.0]), np.array([-2.0, 2.0]))
    r0, r1, c0, c1 = int(rows[0]), int(rows[1]), int(cols[0]), int(cols[1])
    seen[r0:r1 + 1, c0:c1 + 1] = True
    occ[r0:r1 + 1, c0] = occ[r0, c0:c1 + 1] = occ[r1, c0:c1 + 1] = 2
    occ[r0:r1 + 1:hit_every, c1] = 2
    mid = (r0 + r1) // 2
    occ[mid - door_cells // 2:mid + door_cells // 2, c1] = 0
    return VisibilityGrid(seen=seen, occ=occ, origin_x_m=g.origin_x_m, origin_y_m=g.origin_y_m, cell_m=g.cell_m)


def test_novelty_through_gaps_narrower_than_a_door_counts_the_gap_weight_a_door_stays_open():
    """A face whose hits lie 0.4 m apart hides what is behind it (a house: 100 m of tour to furniture)."""
    fan = ray_fan(12.0, rays=360, step_m=0.05)
    at = np.array([[0.0, 0.0], [1.5, 0.0]])
    grazed, door = _room_with_east_wall(hit_every=8), _room_with_east_wall(door_cells=16)
    full, weighed = expected_novelty(grazed, at, fan), expected_novelty(grazed, at, fan, gap_weight=0.3)
    assert np.all(full > 5.0) and np.allclose(weighed, 0.3 * full, rtol=0.1)
    full, weighed = expected_novelty(door, at, fan), expected_novelty(door, at, fan, gap_weight=0.3)
    assert np.all(full > 15.0) and np.all(weighed > 0.65 * full)  # most rays pass the middle of a 0.8 m door
    assert np.all(expected_novelty(_room_with_east_wall(), at, fan, gap_weight=0.3) == 0.0)


def test_the_screened_ray_casting_counts_what_the_plain_one_does_and_less_behind_a_screen():
    rng = np.random.default_rng(5)
    seen, opaque = rng.random((120, 120)) < 0.6, rng.random((120, 120)) < 0.02
    screen = opaque | (rng.random((120, 120)) < 0.05)
    fan = ray_fan(4.0, rays=72, step_m=0.1)
    xy = rng.uniform(1.0, 5.0, (40, 2))
    grid = {"origin_x_m": 0.0, "origin_y_m": 0.0, "cell_m": 0.05}
    plain = novelty_weights(xy, fan.dx, fan.dy, fan.opaque_from, seen=seen, opaque=opaque, **grid)
    total, open_ = screened_weights(xy, fan.dx, fan.dy, fan.opaque_from, seen=seen, opaque=opaque, screen=screen,
                                    **grid)
    assert np.array_equal(total, plain) and np.all(open_ <= total) and np.any(open_ < total)
    _, unscreened = screened_weights(xy, fan.dx, fan.dy, fan.opaque_from, seen=seen, opaque=opaque,
                                     screen=np.zeros_like(screen), **grid)
    assert np.array_equal(unscreened, plain)


@pytest.mark.parametrize("seed", range(8))
def test_the_compiled_sweep_update_is_the_numpy_one(seed: int) -> None:
    """``raycast.apply_sweep`` against the numpy update ``integrate_scan`` made before it was compiled
    (unique free cells minus the hit cells, then the clamped evidence), on random cells with repeats."""
    from services.belief.raycast import apply_sweep

    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(5, 60)), int(rng.integers(5, 60))
    was_seen = rng.random((h, w)) < 0.5
    occ0 = rng.integers(-6, 7, size=(h, w)).astype(np.int8)
    free = (rng.integers(0, h, 400), rng.integers(0, w, 400))
    n_hits = int(rng.integers(0, 60))
    hits = (rng.integers(0, h, n_hits), rng.integers(0, w, n_hits))
    free_flat = np.unique(free[0] * w + free[1])
    hit_flat = np.unique(hits[0] * w + hits[1])
    free_flat = np.setdiff1d(free_flat, hit_flat, assume_unique=True)
    seen_ref, occ_ref = was_seen.copy(), occ0.copy()
    sflat, oflat = seen_ref.reshape(-1), occ_ref.reshape(-1)
    sflat[free_flat] = True
    sflat[hit_flat] = True
    touched = np.concatenate([free_flat, hit_flat])
    was = oflat[touched] > 0
    oflat[free_flat] = np.maximum(oflat[free_flat].astype(np.int16) - 1, -6).astype(np.int8)
    oflat[hit_flat] = np.minimum(oflat[hit_flat].astype(np.int16) + 2, 6).astype(np.int8)
    now = oflat[touched] > 0
    box_cells = touched[(was != now) | ~was_seen.reshape(-1)[touched]]
    seen, occ = was_seen.copy(), occ0.copy()
    flipped, box, delta = apply_sweep(seen, occ, was_seen, free, hits, hit=2, clamp=6)
    np.testing.assert_array_equal(seen, seen_ref)
    np.testing.assert_array_equal(occ, occ_ref)
    np.testing.assert_array_equal(np.sort(flipped), np.sort(touched[was != now]))
    assert delta == int(np.count_nonzero(now & ~was)) - int(np.count_nonzero(was & ~now))
    br, bc = np.divmod(box_cells, w)
    assert box == ((int(br.min()), int(br.max()) + 1, int(bc.min()), int(bc.max()) + 1) if box_cells.size
                   else (0, 0, 0, 0))


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_polygon_marking_is_the_numpy_one(seed: int) -> None:
    """``raycast.mark_new`` against the numpy ``_fill_sweep`` used before it was compiled."""
    from services.belief.raycast import mark_new

    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 40)), int(rng.integers(1, 40)))
    window = rng.random(shape) < rng.uniform(0.0, 1.0)
    inside = rng.random(shape) < rng.uniform(0.0, 1.0)
    new = inside & ~window
    rows, cols = np.nonzero(new.any(axis=1))[0], np.nonzero(new.any(axis=0))[0]
    expected = (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1) if rows.size else (0, 0, 0, 0)
    marked = window.copy()
    assert mark_new(marked, inside) == expected
    np.testing.assert_array_equal(marked, window | inside)
