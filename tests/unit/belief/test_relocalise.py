"""The lidar's verdict on the localisation: kidnap detection and global re-localisation on a known grid."""

import math
import struct

import numpy as np
import pytest

from schemas.simulator import LaserScan
from services.belief.config import BeliefConfig
from services.belief.relocalise import GridFit, global_match, is_kidnapped, scan_fit
from services.belief.visibility import VisibilityGrid, integrate_scan

CFG = BeliefConfig()
BEAMS = 360
# An asymmetric floor: a 10 x 6 m room with a box and an alcove, as wall segments.
WALLS = [((0, 0), (10, 0)), ((10, 0), (10, 6)), ((10, 6), (3, 6)), ((3, 6), (3, 8)), ((3, 8), (0, 8)),
         ((0, 8), (0, 0)), ((6, 2), (7, 2)), ((7, 2), (7, 3.5)), ((7, 3.5), (6, 3.5)), ((6, 3.5), (6, 2))]


def _ray(x, y, a):
    best = 12.0
    dx, dy = math.cos(a), math.sin(a)
    for (x1, y1), (x2, y2) in WALLS:
        ex, ey = x2 - x1, y2 - y1
        den = dx * ey - dy * ex
        if abs(den) < 1e-12:
            continue
        t = ((x1 - x) * ey - (y1 - y) * ex) / den
        u = ((x1 - x) * dy - (y1 - y) * dx) / den
        if t > 1e-6 and 0 <= u <= 1:
            best = min(best, t)
    return best


def scan_at(x, y, yaw):
    inc = 2 * math.pi / BEAMS
    ranges = [_ray(x, y, yaw + k * inc) for k in range(BEAMS)]
    return LaserScan(tick=0, angle_min_rad=0.0, angle_increment_rad=inc, range_min_m=0.12, range_max_m=12.0,
                     beam_count=BEAMS, ranges_m=struct.pack(f"<{BEAMS}f", *ranges))


@pytest.fixture(scope="module")
def mapped():
    grid = VisibilityGrid.empty(5.0, 4.0, extent_m=20.0, cell_m=0.2)
    angles = np.arange(BEAMS) * 2 * math.pi / BEAMS
    for x, y in [(1.5, 1.5), (4.0, 1.5), (8.5, 1.5), (8.5, 4.5), (5.0, 4.8), (1.5, 4.5), (1.5, 7.0)]:
        s = scan_at(x, y, 0.3)
        ranges = np.frombuffer(s.ranges_m, dtype="<f4").astype(float)
        grid = integrate_scan(grid, ranges, angles, x_m=x, y_m=y, yaw_rad=0.3, range_min_m=0.12, range_max_m=12.0)
    return GridFit(grid)


def test_the_sweep_fits_where_the_robot_is_and_not_where_it_was_carried_from(mapped):
    here = scan_fit(mapped, scan_at(8.0, 4.0, 1.0), 8.0, 4.0, 1.0, CFG)
    assert here.fit > 0.95 and here.points >= CFG.kidnap_min_points
    assert not is_kidnapped(scan_fit(mapped, scan_at(8.0, 4.0, 1.0), 8.0, 4.0, 1.0, CFG, strict=True), CFG)
    # the robot is at (2, 1.5) facing 2.6 rad, the belief still thinks (8, 4) facing 1.0: a kidnapping
    carried = scan_fit(mapped, scan_at(2.0, 1.5, 2.6), 8.0, 4.0, 1.0, CFG, strict=True)
    assert is_kidnapped(carried, CFG)
    # a small drift is no kidnapping
    drift = scan_fit(mapped, scan_at(8.0, 4.0, 1.0), 8.12, 3.9, 1.03, CFG, strict=True)
    assert not is_kidnapped(drift, CFG)


@pytest.mark.parametrize("pose", [(2.0, 1.5, 2.6), (8.7, 4.9, -1.2), (1.2, 7.2, 0.4)])
def test_the_global_match_finds_the_pose_and_heading_anywhere_in_the_map(mapped, pose):
    found = global_match(mapped, scan_at(*pose), CFG)
    assert found is not None
    assert math.hypot(found.x_m - pose[0], found.y_m - pose[1]) < 0.25
    assert abs(math.remainder(found.yaw_rad - pose[2], 2 * math.pi)) < 0.1


def test_a_sweep_that_fits_two_places_proposes_nothing():
    grid = VisibilityGrid.empty(5.0, 3.0, extent_m=20.0, cell_m=0.2)
    angles = np.arange(BEAMS) * 2 * math.pi / BEAMS
    global WALLS
    saved = WALLS
    try:  # a plain rectangle: every pose has a twin turned by half a turn
        WALLS = [((0, 0), (10, 0)), ((10, 0), (10, 6)), ((10, 6), (0, 6)), ((0, 6), (0, 0))]
        for x, y in [(2.0, 3.0), (5.0, 3.0), (8.0, 3.0)]:
            s = scan_at(x, y, 0.0)
            grid = integrate_scan(grid, np.frombuffer(s.ranges_m, dtype="<f4").astype(float), angles, x_m=x, y_m=y,
                                  yaw_rad=0.0, range_min_m=0.12, range_max_m=12.0)
        assert global_match(GridFit(grid), scan_at(3.0, 2.0, 0.5), CFG) is None
    finally:
        WALLS = saved


def _observation(step, odom, true_pose, view_id=-1):
    from schemas.base import Pose2D
    from schemas.perception import Observation

    scan = scan_at(*true_pose)
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4")
    sectors = [float(ranges[k * 30:(k + 1) * 30].min()) for k in range(12)]  # sector k: yaw [k, k+1) * 30 deg
    return Observation(step=step, view_id=view_id, match_score=0.5, is_new_view=view_id < 0, view_count=0,
                       sector_free_m=sectors, odom=Pose2D(x_m=odom[0], y_m=odom[1], yaw_rad=odom[2]), tick=step,
                       scan=scan)


def test_a_kidnapped_belief_is_lost_at_once_and_finds_itself_from_the_lidar():
    """Odometry starts at the true start (identity frames); the kidnap moves the truth, not the odometry."""
    from services.belief import core

    belief = core.initial_belief(CFG)
    route = [(1.5, 1.5), (2.2, 1.5), (2.9, 1.5), (3.6, 1.8), (4.3, 1.5), (5.0, 1.2), (5.5, 1.0), (8.0, 1.0),
             (8.5, 1.6), (8.5, 2.3), (8.5, 3.0), (8.5, 3.7), (8.5, 4.4), (7.8, 4.6), (7.1, 4.6), (6.4, 4.6)]
    step = 0
    for x, y in route:
        belief, _ = core.step(belief, _observation(step, (x, y, 0.0), (x, y, 0.0)), CFG)
        step += 1
    assert belief.localised
    odom = list(route[-1]) + [0.0]
    truth = [2.2, 1.5, 1.9]  # carried back near the start and turned: odometry knows nothing
    history = []
    for _ in range(6):
        belief, _ = core.step(belief, _observation(step, tuple(odom), tuple(truth)), CFG)
        step += 1
        error = math.hypot(belief.believed_x_m - truth[0], belief.believed_y_m - truth[1])
        history.append((belief.localised, error))
        # drive 0.3 m ahead in the robot frame: odometry and truth move alike from here on
        odom[0] += 0.3 * math.cos(odom[2])
        odom[1] += 0.3 * math.sin(odom[2])
        truth[0] += 0.3 * math.cos(truth[2])
        truth[1] += 0.3 * math.sin(truth[2])
    assert not history[0][0], "the kidnap is noticed at the first observation"
    assert all(not localised or error <= 1.0 for localised, error in history), history
    back = next(k for k, (localised, error) in enumerate(history) if localised and error < 0.5)
    assert back <= 3, history


@pytest.mark.parametrize("strict", [False, True])
def test_the_fit_of_many_poses_is_the_fit_of_each_beam_at_its_own_heading(mapped, strict):
    """``_poses_fit`` computes each heading's beam directions once; the counts are those of the direct formula."""
    from services.belief.relocalise import _endpoints, _poses_fit

    gf = mapped
    ranges, angles = _endpoints(scan_at(4.0, 3.0, 0.3), 2)
    rng = np.random.default_rng(5)
    xs, ys = 1.0 + 8.0 * rng.random((7, 9)), 1.0 + 4.0 * rng.random((7, 9))
    yaws = rng.choice(np.linspace(-math.pi, math.pi, 5), size=(7, 9))
    a = yaws[..., None] + angles
    want = gf.score(xs[..., None] + ranges * np.cos(a), ys[..., None] + ranges * np.sin(a), strict=strict)
    got = _poses_fit(gf, ranges, angles, xs, ys, yaws, strict=strict)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_the_global_match_in_chunks_is_the_match_in_one_pass(mapped, monkeypatch):
    """The coarse pass scored a few lattice points at a time proposes what one pass over all of them does."""
    from services.belief import relocalise

    scan = scan_at(8.7, 4.9, -1.2)
    monkeypatch.setattr(relocalise, "COARSE_CHUNK_POSES", 10**9)
    whole = global_match(mapped, scan, CFG)
    for poses in (1, 37, 500):
        monkeypatch.setattr(relocalise, "COARSE_CHUNK_POSES", poses)
        assert global_match(mapped, scan, CFG) == whole
    assert whole is not None
