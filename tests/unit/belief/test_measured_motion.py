"""The belief dead-reckons from the observations' odometry and cross-checks the MoveResult's report.

The case of warehouse_large start 0, step 72: a move reported a half turn (dyaw ~ pi) and a whole
step, while the robot's odometry (and its true heading) barely changed. The belief must follow the
odometry, not the report.
"""

import dataclasses
import math

from schemas.base import Pose2D
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from services.belief.config import BeliefConfig
from services.belief.core import initial_belief, measured_motion, step


def _obs(step_: int, tick: int, x: float, y: float, yaw: float, move: MoveResult | None = None) -> Observation:
    return Observation(step=step_, view_id=-1, match_score=-1.0, is_new_view=False, view_count=0,
                       sector_free_m=[3.0] * 12, odom=Pose2D(x_m=x, y_m=y, yaw_rad=yaw), tick=tick, move=move)


def _move(goal_id: int, dx: float, dy: float, dyaw: float, start: Pose2D, final: Pose2D) -> MoveResult:
    return MoveResult(goal_id=goal_id, status=MoveStatus.REACHED, action=0, target_place_id=-1,
                      start_odom=start, final_odom=final, believed_dx_m=dx, believed_dy_m=dy,
                      believed_dyaw_rad=dyaw, distance_m=0.1, duration_s=4.0, tick=10)


def test_a_stale_half_turn_report_is_overruled_by_the_odometry():
    cfg = BeliefConfig(visibility_enabled=False, scan_match_enabled=False)
    b, _ = step(initial_belief(cfg), _obs(0, 0, 0.0, 0.0, 0.9), cfg)
    stale = Pose2D(x_m=-0.6, y_m=0.2, yaw_rad=0.9 - math.pi)
    final = Pose2D(x_m=0.05, y_m=0.0, yaw_rad=0.9)
    bad = _move(1, -0.65, 0.0, math.pi, stale, final)  # what a move started from an old pose reports
    obs = _obs(1, 41, 0.05, 0.0, 0.9, bad)
    (dx, dy, dyaw), disagreed = measured_motion(b, obs, cfg)
    assert disagreed
    assert abs(dyaw) < 1e-9 and math.hypot(dx - 0.05, dy) < 1e-9
    after, report = step(b, obs, cfg)
    assert report.move_disagreed
    assert abs(after.believed_yaw_rad - 0.9) < 1e-9  # no phantom half turn


def test_the_odometry_is_rotated_into_the_believed_frame_and_an_honest_report_agrees():
    cfg = BeliefConfig(visibility_enabled=False, scan_match_enabled=False)
    b, _ = step(initial_belief(cfg), _obs(0, 0, 1.0, 1.0, 0.0), cfg)
    b = type(b)(**{**{f: getattr(b, f) for f in b.__slots__}, "believed_yaw_rad": math.pi / 2})
    # believed frame = odom frame turned by +90 degrees: odom +x is believed +y
    honest = _move(1, 0.0, 0.5, 0.1, Pose2D(x_m=1.0, y_m=1.0), Pose2D(x_m=1.5, y_m=1.0, yaw_rad=0.1))
    (dx, dy, dyaw), disagreed = measured_motion(b, _obs(1, 30, 1.5, 1.0, 0.1, honest), cfg)
    assert not disagreed
    assert abs(dx) < 1e-9 and abs(dy - 0.5) < 1e-9 and abs(dyaw - 0.1) < 1e-9


def test_without_a_reference_or_after_a_simulator_restart_the_report_is_used():
    cfg = BeliefConfig(visibility_enabled=False, scan_match_enabled=False)
    b, _ = step(initial_belief(cfg), _obs(0, 50, 0.0, 0.0, 0.0), cfg)
    report = _move(1, 0.3, 0.0, 0.2, Pose2D(x_m=0.0, y_m=0.0), Pose2D(x_m=0.3, y_m=0.0, yaw_rad=0.2))
    restarted = _obs(1, 3, 0.0, 0.0, 0.0, report)  # tick went back: the odometry frame restarted
    assert measured_motion(b, restarted, cfg) == ((0.3, 0.0, 0.2), False)


def test_a_restored_belief_measures_the_move_made_after_its_last_checkpoint(tmp_path):
    """A run can stop with a move under way (``cogmap explore`` then ``cogmap reach``): the first
    observation after the restore has no ``MoveResult``, so only the checkpointed odometry tells the
    belief that the robot turned and moved since."""
    from services.belief import checkpoint

    cfg = BeliefConfig(visibility_enabled=False, scan_match_enabled=False)
    b, _ = step(initial_belief(cfg), _obs(0, 0, 0.0, 0.0, 0.0), cfg)
    checkpoint.save_snapshot(tmp_path / "s.npz", b, map_seq=1, state_seq=1)
    restored, _, _ = checkpoint.load_snapshot(tmp_path / "s.npz", cfg)
    assert restored.last_odom == b.last_odom
    import numpy as np

    from services.belief.visibility import VisibilityGrid
    grid = VisibilityGrid.empty(0.0, 0.0, extent_m=4.0, cell_m=0.5)
    b2 = dataclasses.replace(b, grid=grid, novelty_m2=np.array([2.5]))
    checkpoint.save_snapshot(tmp_path / "s.npz", b2, map_seq=1, state_seq=1)
    again, _, _ = checkpoint.load_snapshot(tmp_path / "s.npz", cfg)
    assert again.grid is not None and again.grid.shape == grid.shape and again.grid.origin_x_m == grid.origin_x_m
    assert again.novelty_m2 is not None and again.novelty_m2.tolist() == [2.5]
    (dx, dy, dyaw), _ = measured_motion(restored, _obs(1, 20, 0.3, 0.0, 1.6), cfg)
    assert math.isclose(dx, 0.3) and math.isclose(dy, 0.0, abs_tol=1e-9) and math.isclose(dyaw, 1.6)
