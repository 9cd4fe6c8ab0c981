"""The pure controller core on a tiny kinematic sim (``gridsim``) and on hand-made scans."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from schemas.base import Point2D, Pose2D
from schemas.geometry import wrap_angle
from schemas.motion import MoveStatus
from schemas.planner import MoveTo
from schemas.simulator import LaserScan, Odometry
from services.motion import controller, field
from services.motion.config import ControllerConfig
from tests.unit.motion.gridsim import GridWorld, KinematicSim, drive

CFG = ControllerConfig()


def move_to(*points: tuple[float, float], goal_id: int = 1, start: tuple[float, float, float] = (0, 0, 0),
            **kw) -> MoveTo:
    return MoveTo(goal_id=goal_id, waypoints=[Point2D(x_m=x, y_m=y) for x, y in points],
                  believed_start=Pose2D(x_m=start[0], y_m=start[1], yaw_rad=start[2]), **kw)


def empty_scan(tick: int = 0, beams: int = 8) -> LaserScan:
    return LaserScan(tick=tick, angle_min_rad=0.0, angle_increment_rad=2 * math.pi / beams, range_min_m=0.12,
                     range_max_m=10.0, beam_count=beams, ranges_m=struct.pack(f"<{beams}f", *[10.0] * beams))


def odom_at(tick: int, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> Odometry:
    return Odometry(tick=tick, odom_x_m=x, odom_y_m=y, odom_yaw_rad=yaw, v_mps=0.0, w_radps=0.0)


# --- geometry -------------------------------------------------------------------------------------


def test_scan_points_skip_dropped_and_no_return_beams():
    scan = LaserScan(tick=0, angle_min_rad=0.0, angle_increment_rad=math.pi / 2, range_min_m=0.12,
                     range_max_m=12.0, beam_count=4, ranges_m=struct.pack("<4f", 1.0, 0.0, 12.0, 2.0))
    pts = field.scan_points(scan)
    assert pts.shape == (2, 2)
    np.testing.assert_allclose(pts, [[1.0, 0.0], [0.0, -2.0]], atol=1e-6)


def test_free_travel_stops_the_safety_disc_at_a_wall():
    wall = np.array([[1.0, y] for y in np.linspace(-1, 1, 81)])
    travel = field.free_travel(wall, np.array([0.0, math.pi / 2, math.pi]), config=CFG)
    assert travel[0] == pytest.approx(1.0 - CFG.safety_distance_m, abs=1e-9)
    assert travel[1] > 1.0 and math.isinf(travel[2])


def test_point_inside_safety_distance_vetoes_approach_but_not_sliding_away():
    close = np.array([[0.25, 0.0]])
    travel = field.free_travel(close, np.array([0.0, math.radians(30), math.pi / 2, math.pi]), config=CFG)
    assert travel[0] == 0.0 and travel[1] == 0.0
    assert travel[2] > 1.0 and travel[3] > 1.0


def every_pair_travel(points: np.ndarray, headings: np.ndarray, config: ControllerConfig) -> np.ndarray:
    """``free_travel`` by its definition: every point against every heading (the code before the cones)."""
    outer_r, inner_r = config.safety_distance_m, config.body.radius_m + config.contact_margin_m
    px, py = points[:, 0:1], points[:, 1:2]
    ux, uy = np.cos(headings)[None, :], np.sin(headings)[None, :]
    proj, perp, dist = px * ux + py * uy, np.abs(px * uy - py * ux), np.hypot(px, py)
    outer = dist >= outer_r
    with np.errstate(invalid="ignore"):
        t_outer = np.where(outer & (proj > 0) & (perp < outer_r),
                           proj - np.sqrt(np.maximum(outer_r * outer_r - perp * perp, 0.0)), math.inf)
        t_inner = np.where(~outer & (proj > 0) & (perp < inner_r),
                           np.maximum(proj - np.sqrt(np.maximum(inner_r * inner_r - perp * perp, 0.0)), 0.0),
                           math.inf)
    veto = ~outer & (proj > math.cos(config.approach_veto_rad) * dist)
    return np.maximum(np.where(veto, 0.0, np.minimum(t_outer, t_inner)).min(axis=0), 0.0)


@pytest.mark.parametrize("seed", range(4))
def test_free_travel_tests_only_each_points_cone_and_gives_every_pairs_exact_answer(seed):
    # Random scans near and far, on a 1 cm raster too (ties), against the escape's fan of headings
    # turned anywhere (across the branch cut at +-pi) and against scattered headings beyond +-2 pi.
    rng = np.random.default_rng(seed)
    for k in range(150):
        n = int(rng.integers(1, 400))
        angle, rng_m = rng.uniform(-math.pi, math.pi, n), rng.uniform(0.05, 3.0 if k % 2 else 10.0, n)
        points = np.column_stack((rng_m * np.cos(angle), rng_m * np.sin(angle)))
        if k % 3 == 0:
            points = np.round(points, 2)
        if k % 2:
            headings = np.concatenate(([rng.uniform(-4, 4)], rng.uniform(-3, 3) + np.linspace(-math.pi, math.pi, 73)))
        else:
            headings = rng.uniform(-7, 7, int(rng.integers(1, 80)))
        assert np.array_equal(field.free_travel(points, headings, config=CFG), every_pair_travel(points, headings, CFG))


def test_field_repulsion_uses_the_robot_frame():
    # A wall just left of the robot pushes the field heading to the right whatever the robot's yaw is:
    # the scan and the goal are both in the robot frame.
    wall = np.array([[x, 0.35] for x in np.linspace(-0.5, 1.5, 60)])
    heading = field.field_direction(wall, (2.0, 0.0), beam_spacing_rad=math.radians(1), config=CFG)
    assert heading < -0.05


# --- behaviour near obstacles ---------------------------------------------------------------------


def dead_end() -> GridWorld:
    # A corridor 0.9 m wide closed at x = 4 m; the goal lies beyond its end wall.
    return GridWorld.from_boxes(6, 6, [(0, 2.5, 4, 2.55), (0, 3.45, 4, 3.5), (4, 2.5, 4.1, 3.5)])


def test_wall_ahead_slows_stops_before_the_safety_distance_and_reports_blocked():
    sim = KinematicSim(dead_end(), 1.0, 3.0, 0.0)
    run = drive(sim, move_to((4.0, 0.0)))
    assert run.result.status is MoveStatus.BLOCKED
    assert "no open heading" in run.result.failure_reason
    assert sim.contacts == 0
    front = field.scan_points(sim.scan())
    ahead = front[(front[:, 0] > 0) & (np.abs(front[:, 1]) < CFG.body.radius_m)]
    assert np.min(np.hypot(ahead[:, 0], ahead[:, 1])) > CFG.safety_distance_m
    speeds = [t.v_mps for t in run.twists]
    assert max(speeds) == pytest.approx(CFG.max_v_mps)
    assert speeds[-1] == 0.0
    # it slowed down before stopping: the last moving commands were below full speed
    moving = [v for v in speeds if v > 0]
    assert moving[-1] < 0.5 * CFG.max_v_mps
    assert run.result.duration_s == pytest.approx(run.result.tick * CFG.control_period_s)


def test_obstacle_beside_the_path_is_driven_around():
    world = GridWorld.from_boxes(6, 6, [(2.3, 2.8, 2.7, 3.15)])
    sim = KinematicSim(world, 1.0, 3.0, 0.0)
    run = drive(sim, move_to((3.0, 0.0)))
    assert run.result.status is MoveStatus.REACHED
    assert sim.contacts == 0 and run.min_clearance > CFG.body.radius_m
    assert math.hypot(sim.x - 4.0, sim.y - 3.0) < 0.2


def test_wall_across_the_path_is_followed_around_its_end():
    world = GridWorld.from_boxes(6, 6, [(3.0, 1.5, 3.2, 4.5)])
    sim = KinematicSim(world, 1.0, 3.0, 0.0)
    run = drive(sim, move_to((4.0, 0.0)))
    assert run.result.status is MoveStatus.REACHED
    assert sim.contacts == 0
    assert any(i.mode == field.MODE_ESCAPE for i in run.infos)


def test_goal_behind_turns_in_place_first():
    sim = KinematicSim(GridWorld.from_boxes(6, 6, []), 3.0, 3.0, 0.0)
    run = drive(sim, move_to((-2.0, 0.0)))
    assert run.result.status is MoveStatus.REACHED
    first = run.twists[:8]
    assert all(t.v_mps == 0.0 for t in first)
    assert all(abs(t.w_radps) > 0 for t in first[1:])
    assert run.infos[0].mode == controller.MODE_TURN


def test_commands_respect_speed_and_acceleration_limits():
    world = GridWorld.from_boxes(6, 6, [(2.3, 2.8, 2.7, 3.15)])
    sim = KinematicSim(world, 1.0, 3.0, 0.5)
    run = drive(sim, move_to((3.0, 0.5)))
    v = np.array([t.v_mps for t in run.twists])
    w = np.array([t.w_radps for t in run.twists])
    assert np.all(v >= 0) and np.all(v <= CFG.max_v_mps + 1e-12) and np.all(np.abs(w) <= CFG.max_w_radps + 1e-12)
    dt = CFG.control_period_s
    assert np.all(np.diff(v) <= CFG.max_accel_mps2 * dt + 1e-9)
    assert np.all(np.abs(np.diff(w)) <= CFG.max_alpha_radps2 * dt + 1e-9)


def test_lidar_dropouts_do_not_cause_contact():
    sim = KinematicSim(dead_end(), 1.0, 3.0, 0.0, drop_every=4)
    run = drive(sim, move_to((4.0, 0.0)))
    assert run.result.status is MoveStatus.BLOCKED and sim.contacts == 0


# --- waypoints and frames -------------------------------------------------------------------------


def test_waypoint_list_is_followed_with_a_larger_intermediate_tolerance():
    world = GridWorld.from_boxes(6, 6, [])
    sim = KinematicSim(world, 1.0, 1.0, 0.0)
    run = drive(sim, move_to((2.0, 0.0), (2.0, 2.0), (0.5, 2.5)))
    assert run.result.status is MoveStatus.REACHED
    assert math.hypot(sim.x - 1.5, sim.y - 3.5) <= 0.15 + 1e-9
    # far longer than the 2.9 m straight line to the last waypoint, a little shorter than the polyline
    assert 4.5 < run.result.distance_m < 5.6


@pytest.mark.parametrize("odom_offset", [0.0, 0.7, -2.5])
def test_drift_in_odometry_yaw_drives_the_believed_displacement(odom_offset):
    # The robot faces world +x. The belief thinks it faces its own +y (yaw pi/2) at (5, 5); odometry
    # has some other yaw. "Go 1.5 m ahead and 0.5 m right" in the believed frame must come out as the
    # same displacement relative to the robot in the world, and be reported back in the believed frame.
    sim = KinematicSim(GridWorld.from_boxes(6, 6, []), 1.0, 3.0, 0.0, odom_yaw_offset_rad=odom_offset)
    start = (5.0, 5.0, math.pi / 2)
    run = drive(sim, move_to((5.5, 6.5), start=start))
    assert run.result.status is MoveStatus.REACHED
    assert sim.x - 1.0 == pytest.approx(1.5, abs=0.15)
    assert sim.y - 3.0 == pytest.approx(-0.5, abs=0.15)
    assert run.result.believed_dx_m == pytest.approx(0.5, abs=0.15)
    assert run.result.believed_dy_m == pytest.approx(1.5, abs=0.15)
    assert run.result.believed_dyaw_rad == pytest.approx(
        wrap_angle(run.result.final_odom.yaw_rad - run.result.start_odom.yaw_rad))
    assert run.result.start_odom.yaw_rad == pytest.approx(wrap_angle(odom_offset))


# --- statuses -------------------------------------------------------------------------------------


def test_stalled_when_odometry_does_not_move():
    cfg = ControllerConfig(stall_time_s=2.0, escape_after_s=1.0)
    state, _ = controller.start_goal(controller.initial_state(), move_to((2.0, 0.0)), odom_at(0), config=cfg)
    for tick in range(100):
        out = controller.step(state, empty_scan(tick), odom_at(tick), config=cfg)
        state = out.state
        if out.result:
            break
    assert out.result.status is MoveStatus.STALLED
    assert out.result.tick == 20 and out.result.duration_s == pytest.approx(2.0)
    assert out.twist.v_mps == 0.0 and out.twist.w_radps == 0.0
    assert state.goal is None


def test_timeout_in_simulated_time():
    state, _ = controller.start_goal(controller.initial_state(), move_to((50.0, 0.0), timeout_s=1.0),
                                     odom_at(5), config=CFG)
    x = 0.0
    for tick in range(5, 100):
        out = controller.step(state, empty_scan(tick), odom_at(tick, x=x), config=CFG)
        state = out.state
        if out.result:
            break
        x += out.twist.v_mps * CFG.control_period_s
    assert out.result.status is MoveStatus.TIMEOUT
    assert out.result.tick == 15 and out.result.duration_s == pytest.approx(1.0)
    assert out.result.distance_m == pytest.approx(x)


def test_newer_goal_cancels_and_echoes_the_old_goal():
    move = move_to((2.0, 0.0), goal_id=4, action=3, target_place_id=9)
    state, none = controller.start_goal(controller.initial_state(), move, odom_at(0), config=CFG)
    assert none is None
    out = controller.step(state, empty_scan(0), odom_at(0), config=CFG)
    same, dup = controller.start_goal(out.state, move, odom_at(1, x=0.01), config=CFG)
    assert dup is None and same is out.state
    state, cancelled = controller.start_goal(out.state, move_to((0.0, 1.0), goal_id=5), odom_at(1, x=0.01), config=CFG)
    assert cancelled.status is MoveStatus.CANCELLED and cancelled.goal_id == 4
    assert cancelled.action == 3 and cancelled.target_place_id == 9
    assert "superseded by goal 5" in cancelled.failure_reason
    assert cancelled.distance_m == pytest.approx(0.01)
    assert state.goal.goal_id == 5 and state.v_mps == 0.0


def test_cancel_goal_when_idle_is_a_no_op():
    state = controller.initial_state()
    assert controller.cancel_goal(state, odom_at(0), reason="x", config=CFG) == (state, None)


def test_reached_result_echoes_the_move():
    sim = KinematicSim(GridWorld.from_boxes(6, 6, []), 1.0, 3.0, 0.0)
    run = drive(sim, move_to((1.0, 0.0), action=2, target_place_id=7, goal_id=11))
    r = run.result
    assert (r.status, r.goal_id, r.action, r.target_place_id) == (MoveStatus.REACHED, 11, 2, 7)
    assert r.failure_reason == ""
    assert r.duration_s == pytest.approx((r.tick - 0) * CFG.control_period_s)
    assert r.final_odom.x_m == pytest.approx(sim.x - 1.0, abs=1e-9)
