"""The oracle's next-best-view rule on small maps, and the oracle process's messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evaluation.nbv import NbvSettings, NextBestView, along, path_length_m
from evaluation.oracle import OracleConfig, OracleHandler, world_to_odom
from schemas.base import Pose2D
from schemas.belief import BeliefState
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.planner import Decision, MoveTo
from schemas.simulator import Odometry, TruthState
from worlds.maps import world_from_grid
from worlds.reachability import world_reach

RES = 0.05


def rooms(*, door_rows: tuple[int, int] = (26, 46)) -> np.ndarray:
    """Two 3 m x 3.6 m rooms side by side (x 0.1-3.1 and 3.2-6.2), a wall with a 1 m door between them."""
    solid = np.ones((76, 128), bool)
    solid[2:74, 2:126] = False
    solid[:, 62:64] = True
    solid[door_rows[0]:door_rows[1], 62:64] = False
    return solid


def make(solid: np.ndarray, start: tuple[float, float], **settings: float) -> NextBestView:
    world = world_from_grid(solid, resolution_m=RES, name="rooms")
    return NextBestView(world, world_reach(world, *start, 0.22), NbvSettings(**settings))


def test_the_next_view_is_through_the_door_where_the_unseen_room_is() -> None:
    nbv = make(rooms(door_rows=(30, 42)), (0.8, 1.0))
    nbv.observe(0.8, 1.0, 0.0)
    target = nbv.decide(0.8, 1.0)
    assert target is not None and target.gain_m2 > 2.0
    assert target.xy_m[0] > 2.6  # at or past the door: from there the other room shows
    assert target.path_m[0] == pytest.approx((0.8, 1.0), abs=0.1) and path_length_m(target.path_m) > 1.5


def test_done_once_everything_reachable_has_been_seen() -> None:
    nbv = make(rooms(), (0.8, 1.0))
    for x, y in ((0.8, 1.0), (1.6, 2.8), (3.15, 1.9), (4.8, 1.0), (5.6, 2.8), (2.0, 0.5), (4.5, 3.3)):
        nbv.observe(x, y, 0.0)
    assert nbv.unseen_m2 < 0.1
    assert nbv.decide(4.8, 1.0) is None


def test_more_unseen_area_per_metre_wins() -> None:
    # a wall with one door to a big unseen room and a nook behind a short wall near the robot
    solid = rooms()
    solid[50:52, 5:30] = True  # a low wall in room A hides a strip behind it, near the start
    nbv = make(solid, (0.8, 1.5))
    nbv.observe(0.8, 1.5, 0.0)
    first = nbv.decide(0.8, 1.5)
    assert first is not None
    per_metre = first.gain_m2 / (first.cost_m + 1.0)
    for i in np.flatnonzero(~nbv.used):
        gain = nbv.gain_m2(int(i))
        if gain >= nbv.settings.min_gain_m2:
            cost = nbv._graph.costs(0.8, 1.5)[0][nbv._coarse[i]]
            assert gain / (cost + 1.0) <= per_metre + 1e-9


def test_failed_moves_drop_the_target_and_its_neighbours() -> None:
    nbv = make(rooms(), (0.8, 1.0), max_failures=2)
    nbv.observe(0.8, 1.0, 0.0)
    target = nbv.decide(0.8, 1.0)
    assert target is not None
    nbv.fail(target.index)
    assert not nbv.used[target.index]
    nbv.fail(target.index)
    assert nbv.used[target.index]
    near = np.hypot(*(np.asarray(nbv.xy_m) - target.xy_m).T) <= nbv.settings.failure_radius_m
    assert nbv.used[near].all()
    again = nbv.decide(0.8, 1.0)
    assert again is None or math.dist(again.xy_m, target.xy_m) > nbv.settings.failure_radius_m


def test_waypoints_along_a_path_are_spaced_and_cut() -> None:
    path = [(0.1 * i, 0.0) for i in range(31)]  # 3 m straight
    points = along(path, 1.5, 0.3)
    assert points[-1] == pytest.approx((1.5, 0.0))
    assert all(0.29 <= b[0] - a[0] <= 0.31 for a, b in zip(points, points[1:], strict=False))
    assert along(path, 10.0, 0.3)[-1] == pytest.approx((3.0, 0.0))
    assert along([(1.0, 2.0)], 1.5, 0.3) == [(1.0, 2.0)]


def _truth(x: float, y: float, yaw: float, tick: int = 0) -> TruthState:
    return TruthState(tick=tick, sim_time_s=0.0, true_x_m=x, true_y_m=y, true_yaw_rad=yaw, distance_m=0.0,
                      covered_m2=0.0, coverage_fraction=0.0, free_area_m2=1.0, contacts=0, start_x_m=x, start_y_m=y,
                      start_yaw_rad=yaw)


def _odom(x: float, y: float, yaw: float, tick: int = 0) -> Odometry:
    return Odometry(tick=tick, odom_x_m=x, odom_y_m=y, odom_yaw_rad=yaw, v_mps=0.0, w_radps=0.0)


def test_world_points_go_to_the_odom_frame_through_the_poses_of_one_tick() -> None:
    truth, odom = _truth(2.0, 1.0, math.pi / 2), _odom(0.5, -0.5, 0.0)
    here = world_to_odom((2.0, 1.0), truth, odom)
    assert (here.x_m, here.y_m) == pytest.approx((0.5, -0.5))
    ahead = world_to_odom((2.0, 2.0), truth, odom)  # 1 m ahead of the robot in the world...
    assert (ahead.x_m, ahead.y_m) == pytest.approx((1.5, -0.5))  # ...is 1 m ahead in odometry


def _belief(step: int) -> BeliefState:
    return BeliefState(seq=step, step=step, map_seq=0, current_place_id=0, confidence=1.0, entropy_nats=0.0,
                       believed=Pose2D(x_m=0.0, y_m=0.0), localised=True, place_count=1, view_count=1)


def test_the_oracle_answers_each_belief_step_with_a_decision_and_a_move_in_the_odom_frame() -> None:
    handler = OracleHandler(OracleConfig(world="warehouse_mini"))
    start = handler.world.starts[0]
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    handler.handle(_odom(0.0, 0.0, 0.0))
    assert list(handler.handle(_truth(*start))) == []
    out = list(handler.handle(_belief(0)))
    decision, move = out
    assert isinstance(decision, Decision) and isinstance(move, MoveTo) and not decision.done
    assert decision.goal_id == move.goal_id and move.believed_start == Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0)
    # the waypoints, carried back into the world, lie on free cells toward the target
    c, s = math.cos(start[2]), math.sin(start[2])
    for wp in move.waypoints:
        wx, wy = start[0] + c * wp.x_m - s * wp.y_m, start[1] + s * wp.x_m + c * wp.y_m
        assert handler.world.is_free(wx, wy)
    assert list(handler.handle(_belief(0))) == []  # a step it decided on already
    handler.handle(MoveResult(goal_id=move.goal_id, status=MoveStatus.BLOCKED, action=-1, target_place_id=-1,
                              start_odom=Pose2D(x_m=0.0, y_m=0.0), final_odom=Pose2D(x_m=0.0, y_m=0.0),
                              believed_dx_m=0.0, believed_dy_m=0.0, believed_dyaw_rad=0.0, distance_m=0.0,
                              duration_s=2.0, tick=20))
    assert handler.nbv is not None and handler.nbv.failures.sum() >= 1
    handler.handle(Mission(mission_id=2, kind=MissionKind.STOP))
    assert list(handler.handle(_belief(1))) == []
