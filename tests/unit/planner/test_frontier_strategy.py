import math

import numpy as np
import pytest

from schemas.base import Pose2D
from schemas.belief import BeliefState
from schemas.planner import DecisionStage, PlannerMode
from schemas.robot import RobotBody
from schemas.simulator import LaserScan, Odometry
from services.planner.config import FrontierConfig, PlannerConfig
from services.planner.core import decide
from services.planner.errors import NoPathFound
from services.planner.frontier.grid import (
    OccupancyGrid,
    classify,
    extract_path,
    frontier_clusters,
    passable_mask,
    path_costs,
)
from services.planner.frontier.strategy import FrontierState, rank_frontiers
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, PlanContext

FREE, OCC = -2.0, 2.0
CFG = PlannerConfig(strategy="frontier", body=RobotBody(radius_m=0.1),
                    frontier=FrontierConfig(extent_m=6.0, min_frontier_size_m=0.3, clearance_weight=0.0))


def _belief() -> BeliefState:
    return BeliefState(seq=1, step=1, map_seq=0, current_place_id=0, confidence=1.0, entropy_nats=0.0,
                       believed=Pose2D(x_m=0.0, y_m=0.0), localised=True, place_count=0, view_count=0)


def _room(state_grid: OccupancyGrid, *, left_gap: int, right_gap: int) -> None:
    """A free 2 m x 2 m room around the origin, walls around, with gaps (cells) to the unknown."""
    n = state_grid.shape[0]
    lo = np.zeros((n, n), dtype=np.float32)
    r0, r1 = state_grid.cell_of(0.0, -1.0)[0], state_grid.cell_of(0.0, 1.0)[0]
    c0, c1 = state_grid.cell_of(-1.0, 0.0)[1], state_grid.cell_of(1.0, 0.0)[1]
    lo[r0:r1 + 1, c0:c1 + 1] = FREE
    lo[r0 - 1, c0 - 1:c1 + 2] = OCC
    lo[r1 + 1, c0 - 1:c1 + 2] = OCC
    lo[r0 - 1:r1 + 2, c0 - 1] = OCC
    lo[r0 - 1:r1 + 2, c1 + 1] = OCC
    mid = (r0 + r1) // 2
    lo[mid - left_gap // 2: mid - left_gap // 2 + left_gap, c0 - 1] = 0.0
    lo[mid - right_gap // 2: mid - right_gap // 2 + right_gap, c1 + 1] = 0.0
    state_grid.mark(lo)


def _state(pose=(0.0, 0.0), **gaps) -> FrontierState:
    grid = OccupancyGrid(0.0, 0.0, CFG.frontier)
    _room(grid, **gaps)
    return FrontierState(grid=grid, pose=Pose2D(x_m=pose[0], y_m=pose[1]))


def _plan(state):
    return decide(PlanContext(PlaceGraph(13), _belief(), Goal("explore"), state), CFG)


def test_the_bigger_frontier_wins_at_equal_distance():
    state = _state(left_gap=8, right_gap=20)
    plan = _plan(state)
    assert plan.mode is PlannerMode.FRONTIER and not plan.done
    assert plan.waypoints[-1].x_m > 0.6
    assert plan.start == state.pose and plan.action == -1


def test_the_nearer_frontier_wins_at_equal_size():
    state = _state(pose=(-0.6, 0.0), left_gap=12, right_gap=12)
    plan = _plan(state)
    assert plan.waypoints[-1].x_m < -0.6


def test_a_failed_frontier_is_blacklisted():
    state = _state(left_gap=8, right_gap=20)
    first = _plan(state)
    state.fail()
    second = _plan(state)
    assert first.waypoints[-1].x_m > 0 > second.waypoints[-1].x_m


def test_done_when_no_frontier_is_left():
    state = _state(left_gap=0, right_gap=0)
    plan = _plan(state)
    assert plan.done and not plan.waypoints and plan.diagnostics.stage is DecisionStage.FRONTIER_COMPLETE


def test_waypoints_are_spaced_and_within_the_path_limit():
    state = _state(left_gap=8, right_gap=20)
    plan = _plan(state)
    pts = [(0.0, 0.0)] + [(p.x_m, p.y_m) for p in plan.waypoints]
    gaps = [math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False)]
    assert max(gaps) <= CFG.frontier.waypoint_spacing_m * 1.5 + 1e-9


def test_path_costs_go_around_a_wall_on_the_planning_grid():
    passable = np.ones((10, 10), dtype=bool)
    passable[2:10, 5] = False
    dist, pred = path_costs(passable, (9, 0), 0.1)
    path = extract_path(pred, (9, 0), (9, 9))
    assert path[0] == (9, 0) and path[-1] == (9, 9)
    assert all(passable[c] for c in path)
    assert min(r for r, _ in path) <= 1
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in zip(path, path[1:], strict=False))
    # over the top of the wall: 8 up-ish, 9 across, 8 down-ish; far longer than the 0.9 m straight line
    assert 1.9 < dist[9, 9] < 2.2
    assert dist[9, 0] == 0 and dist[9, 4] == pytest.approx(0.4)
    passable[:, 5] = False
    dist, pred = path_costs(passable, (9, 0), 0.1)
    assert np.isinf(dist[9, 9])
    with pytest.raises(NoPathFound):
        extract_path(pred, (9, 0), (9, 9))


def test_a_clearance_penalty_keeps_the_path_off_a_wall():
    passable = np.ones((9, 30), dtype=bool)
    penalty = np.zeros((9, 30))
    penalty[7:, :] = 3.0  # the bottom rows hug a wall
    dist, pred = path_costs(passable, (8, 0), 0.1, penalty)
    path = extract_path(pred, (8, 0), (8, 29))
    assert sum(r >= 7 for r, _ in path) < 8  # it leaves the wall side and comes back at the end
    assert dist[8, 29] > 2.9


def test_diagonal_steps_do_not_cut_wall_corners():
    passable = np.ones((3, 3), dtype=bool)
    passable[0, 1] = passable[1, 0] = False  # (0, 0) touches (1, 1) only diagonally, past two walls
    dist, _ = path_costs(passable, (1, 1), 1.0)
    assert np.isinf(dist[0, 0])


def test_inflation_closes_a_gap_narrower_than_the_robot():
    occupied = np.zeros((20, 20), dtype=bool)
    occupied[:, 10] = True
    occupied[9:12, 10] = False  # a 0.3 m gap at 0.1 m cells
    free = ~occupied
    assert not passable_mask(free, occupied, 0.1, 0.22)[:, 10].any()
    occupied[5:16, 10] = False  # a 1.1 m gap
    assert passable_mask(free | ~occupied, occupied, 0.1, 0.22)[10, 10]


def test_stop_rule_fires_when_only_small_frontiers_remain():
    state = _state(left_gap=8, right_gap=10)  # 0.4 m and 0.5 m openings: frontiers of about that size
    big = PlannerConfig(strategy="frontier", frontier=CFG.frontier.model_copy(update={"min_frontier_size_m": 0.75}))
    plan = decide(PlanContext(PlaceGraph(13), _belief(), Goal("explore"), state), big)
    assert plan.done and not plan.waypoints and plan.diagnostics.stage is DecisionStage.FRONTIER_COMPLETE
    assert not _plan(_state(left_gap=8, right_gap=10)).done  # the same map with a 0.3 m minimum


def test_a_frontier_near_but_not_on_reachable_space_is_approached():
    # a 0.5 m robot radius keeps the robot 0.55 m off the walls and gap edges the frontier cells lie along
    wide = CFG.frontier.model_copy(update={"body": RobotBody(radius_m=0.5), "approach_m": 0.0})
    state = _state(left_gap=0, right_gap=20)
    done = decide(PlanContext(PlaceGraph(13), _belief(), Goal("explore"), state),
                  CFG.model_copy(update={"frontier": wide}))
    assert done.done
    near = wide.model_copy(update={"approach_m": 0.6})
    plan = decide(PlanContext(PlaceGraph(13), _belief(), Goal("explore"), _state(left_gap=0, right_gap=20)),
                  CFG.model_copy(update={"frontier": near}))
    assert not plan.done and 0.2 < plan.waypoints[-1].x_m < 0.9  # short of the frontier (x 0.97)


def test_decision_on_a_hand_built_grid_picks_the_expected_frontier():
    # a 2 m room, a big opening on the right (1 m), a small one on the left (0.5 m) but the robot is near it:
    # cost = 3 * distance - size; left: 3 * ~0.3 - 0.5 = 0.4, right: 3 * ~1.6 - 1.0 = 3.8 -> left
    state = _state(pose=(-0.6, 0.0), left_gap=10, right_gap=20)
    ranked, search = rank_frontiers(state, CFG.frontier)
    assert [f.target_xy_m[0] < 0 for f in ranked] == [True, False]
    assert ranked[0].distance_m == pytest.approx(0.3, abs=0.15)
    assert ranked[1].distance_m == pytest.approx(1.6, abs=0.2)
    plan = _plan(state)
    assert plan.waypoints[-1].x_m < -0.8
    assert plan.candidates[0].probability == 1.0 and plan.candidates[1].probability == 0.0


def test_a_reached_frontier_that_persists_is_blacklisted():
    state = _state(left_gap=8, right_gap=20)
    first = _plan(state)
    target = state.target_xy_m
    state.pose = Pose2D(x_m=target[0], y_m=target[1])  # standing on it; the map did not change
    second = _plan(state)
    assert first.waypoints[-1].x_m > 0 > second.waypoints[-1].x_m
    assert state.blacklist == [target]


def test_scan_integration_marks_free_and_occupied_cells():
    grid = OccupancyGrid(0.0, 0.0, FrontierConfig(extent_m=8.0))
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = np.full(360, 2.0)
    ranges[1::10] = 0.0
    grid.integrate(ranges, angles, Pose2D(x_m=0.0, y_m=0.0), range_min_m=0.12, range_max_m=12.0)
    assert grid.log_odds[grid.cell_of(1.0, 0.05)] < 0
    assert grid.log_odds[grid.cell_of(2.01, 0.0)] > 0
    assert grid.log_odds[grid.cell_of(3.0, 0.0)] == 0
    closed = OccupancyGrid(0.0, 0.0, FrontierConfig(extent_m=8.0))
    for _ in range(3):
        closed.integrate(np.full(360, 2.0), angles, Pose2D(x_m=0.0, y_m=0.0), range_min_m=0.12, range_max_m=12.0)
    ranked, _ = rank_frontiers(FrontierState(grid=closed, pose=Pose2D(x_m=0.0, y_m=0.0)), closed.config)
    assert ranked == []  # a closed ring of hits: nothing to explore
    opened = OccupancyGrid(0.0, 0.0, FrontierConfig(extent_m=8.0))
    far = np.where(np.abs(angles) < 0.3, 12.0, 2.0)
    opened.integrate(far, angles, Pose2D(x_m=0.0, y_m=0.0), range_min_m=0.12, range_max_m=12.0)
    ranked, _ = rank_frontiers(FrontierState(grid=opened, pose=Pose2D(x_m=0.0, y_m=0.0)), opened.config)
    assert ranked and ranked[0].target_xy_m[0] > 2.5  # the open sector, beyond the ring


def test_a_sweep_sees_the_cells_between_its_beams_but_not_the_wall_between_two_returns() -> None:
    angles = np.linspace(-math.pi, math.pi, 60, endpoint=False)  # 6 degrees apart: 0.84 m at 8 m
    grid = OccupancyGrid(0.0, 0.0, FrontierConfig(extent_m=20.0))
    grid.integrate(np.full(60, 8.0), angles, Pose2D(x_m=0.0, y_m=0.0), range_min_m=0.12, range_max_m=12.0)
    between = 3.0 * math.pi / 180.0  # midway between the beams at 0 and 6 degrees
    assert grid.log_odds[grid.cell_of(7.5 * math.cos(between), 7.5 * math.sin(between))] < 0  # no beam crossed it
    assert grid.log_odds[grid.cell_of(8.0 * math.cos(between), 8.0 * math.sin(between))] == 0  # the wall: unknown
    assert grid.log_odds[grid.cell_of(8.0, 0.0)] > 0  # a return stays a hit


def test_a_doorway_seen_from_afar_is_one_frontier_not_the_ends_of_its_beams() -> None:
    """A room with a 57-degree opening seen to 12 m: its frontier is one arc (office_60 start 1 stopped at 79 %)."""
    grid = OccupancyGrid(0.0, 0.0, FrontierConfig(extent_m=30.0))
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    grid.integrate(np.where(np.abs(angles) < 0.5, 12.0, 3.0), angles, Pose2D(x_m=0.0, y_m=0.0), range_min_m=0.12,
                   range_max_m=12.0)
    rows, cols = grid.window()
    free, occupied = classify(grid.log_odds[rows, cols], grid.config)
    clusters = frontier_clusters(free, occupied, grid.config)
    assert len(clusters) == 1 and clusters[0][0].size * grid.resolution_m > 12.0 * 0.9  # the whole 11.5 m arc


def test_the_grid_grows_when_a_scan_reaches_beyond_it_and_keeps_what_it_knew() -> None:
    config = FrontierConfig(extent_m=4.0, grow_m=2.0, max_range_m=3.0)
    grid = OccupancyGrid(0.0, 0.0, config)
    angles = np.linspace(0.0, 2.0 * np.pi, 90, endpoint=False)
    grid.integrate(np.full(90, 1.0), angles, Pose2D(x_m=0.0, y_m=0.0), range_min_m=0.1, range_max_m=3.0)
    known = grid.log_odds.copy()
    before = grid.cell_of(0.5, 0.0)
    grid.integrate(np.full(90, 2.5), angles, Pose2D(x_m=10.0, y_m=-6.0), range_min_m=0.1, range_max_m=3.0)
    assert grid.shape[1] * grid.resolution_m >= 14.0 and grid.origin_y_m <= -9.0
    after = grid.cell_of(0.5, 0.0)
    assert grid.log_odds[after] == known[before] < 0  # the first scan's free cell is still free
    rows, cols = grid.window(margin=0)
    assert grid.cell_of(0.0, 0.0)[1] >= cols.start and grid.cell_of(12.4, -6.0)[1] < cols.stop


def _scan(tick: int, range_m: float = 1.0) -> LaserScan:
    return LaserScan(tick=tick, angle_min_rad=0.0, angle_increment_rad=2 * math.pi / 8, range_min_m=0.1,
                     range_max_m=12.0, beam_count=8, ranges_m=np.full(8, range_m, "<f4").tobytes())


def _odom(tick: int, x: float, yaw: float = 0.0) -> Odometry:
    return Odometry(tick=tick, odom_x_m=x, odom_y_m=0.0, odom_yaw_rad=yaw, v_mps=0.0, w_radps=0.0)


def test_a_scan_waits_for_the_odometry_of_its_tick() -> None:
    state = FrontierState()
    config = FrontierConfig(extent_m=8.0)
    state.observe_odometry(_odom(4, 0.0))
    assert not state.observe_scan(_scan(5), config)  # the simulator sends tick 5's scan before its odometry
    assert state.grid is None and len(state.pending) == 1
    state.observe_odometry(_odom(5, 1.0, yaw=0.5))
    assert not state.pending and state.last_scan_tick == 5
    assert state.grid is not None and state.grid.log_odds[state.grid.cell_of(1.0, 0.0)] < 0  # at x = 1, not 0


def test_a_scan_whose_odometry_comes_after_the_next_scan_is_not_lost() -> None:
    """Scans and odometry come through two subscriptions, each with its own delivery thread: the odometry of
    tick 5 may come after the scan of tick 6. Before, the scan of tick 5 was then dropped (in 1 to 3 ticks of
    800 on warehouse_mini under a CPU burner), and the frontier baseline's runs parted (issue 17, finding 7)."""
    config = FrontierConfig(extent_m=8.0)
    in_order, crossed = FrontierState(), FrontierState()
    for state in (in_order, crossed):
        state.observe_odometry(_odom(4, 0.0))
    in_order.observe_scan(_scan(5, 1.0), config)
    in_order.observe_odometry(_odom(5, 1.0, yaw=0.5))
    in_order.observe_scan(_scan(6, 2.0), config)
    in_order.observe_odometry(_odom(6, 2.0, yaw=1.0))
    assert not crossed.observe_scan(_scan(5, 1.0), config)
    assert not crossed.observe_scan(_scan(6, 2.0), config)
    crossed.observe_odometry(_odom(5, 1.0, yaw=0.5))
    crossed.observe_odometry(_odom(6, 2.0, yaw=1.0))
    assert in_order.grid is not None and crossed.grid is not None
    np.testing.assert_array_equal(crossed.grid.log_odds, in_order.grid.log_odds)
    assert crossed.last_scan_tick == 6 and not crossed.pending


def test_a_repeated_scan_that_waits_is_kept_once() -> None:
    state = FrontierState()
    config = FrontierConfig(extent_m=8.0)
    state.observe_odometry(_odom(4, 0.0))
    for _ in range(3):  # the simulator re-publishes its tick while nobody drives
        assert not state.observe_scan(_scan(5), config)
    assert len(state.pending) == 1
    state.observe_odometry(_odom(5, 1.0))
    assert state.last_scan_tick == 5 and not state.pending
    assert not state.observe_scan(_scan(5), config)


def test_the_pose_of_a_tick_between_two_samples_is_interpolated() -> None:
    state = FrontierState()
    state.observe_odometry(_odom(2, 0.0, yaw=3.0))
    state.observe_odometry(_odom(6, 2.0, yaw=-3.0))  # the yaw wraps through pi
    pose = state.pose_at(4)
    assert pose is not None and pose.x_m == pytest.approx(1.0)
    assert abs(math.remainder(pose.yaw_rad - math.pi, 2 * math.pi)) < 1e-9
    assert state.pose_at(7) is None and state.pose_at(6) == state.pose


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 45.0])
def test_a_passage_of_0_6_m_is_passable_whichever_way_it_runs_through_the_grid(angle_deg: float) -> None:
    # The odom frame is the start's heading, so a building's passages run at any angle through the
    # grid; clearance from coarse blocks (any occupied cell makes a block occupied) closed 0.6 m
    # passages at 30 and 45 degrees, between furniture and wall in a house, with the robot inside.
    config = FrontierConfig(extent_m=6.0, min_frontier_size_m=0.3)
    grid = OccupancyGrid(0.0, 0.0, config)
    n = grid.shape[0]
    centres = (np.arange(n) + 0.5) * config.resolution_m
    x, y = grid.origin_x_m + centres[None, :], grid.origin_y_m + centres[:, None]
    a = math.radians(angle_deg)
    across = -math.sin(a) * x + math.cos(a) * y
    wall = (np.abs(across) > 0.3) & (np.abs(across) <= 0.4)
    grid.mark(np.where(wall, OCC, np.where(np.abs(across) <= 0.3, FREE, 0.0)).astype(np.float32))
    state = FrontierState(grid=grid, pose=Pose2D(x_m=0.0, y_m=0.0))
    _, search = rank_frontiers(state, config)
    r, c = grid.cell_of(1.5 * math.cos(a), 1.5 * math.sin(a))
    block = ((r - search.origin[0]) // search.factor, (c - search.origin[1]) // search.factor)
    assert np.isfinite(search.distance[block])
