"""The in-process explore loop of ``tests/lidar_run.py`` makes real, well-formed, reproducible observations."""

from schemas.motion import MoveStatus
from tests.lidar_run import LidarRun


def test_observations_are_real_scans_with_their_sectors_odometry_and_move():
    run = LidarRun.start(start_index=1, seed=2)
    run.explore(2)
    first, *after = run.observations
    assert first.move is None and first.step == 0 and first.tick == 0
    assert len(after) == len(run.decisions) == 2
    for i, obs in enumerate(after, start=1):
        assert obs.step == i and obs.scan is not None and obs.scan.tick == obs.tick
        assert len(obs.sector_free_m) == run.belief_config.body.sector_count
        assert 0 < min(obs.sector_free_m) <= max(obs.sector_free_m) <= obs.scan.range_max_m
        assert obs.move is not None and obs.move.status is MoveStatus.REACHED and obs.move.tick == obs.tick
        assert obs.move.action == run.decisions[i - 1].action
        assert obs.tick > run.observations[i - 1].tick
    x, y, yaw = run.sim.odom_pose
    assert (after[-1].odom.x_m, after[-1].odom.y_m, after[-1].odom.yaw_rad) == (x, y, yaw)
    assert run.belief.observations == 3 and run.belief.grid is not None


def test_the_same_start_seed_and_choices_give_the_same_messages():
    def messages():
        run = LidarRun.start(start_index=3, seed=1)
        run.believe(run.move_and_observe(run.sector_move(3)))
        run.explore(1)
        return run.observations, run.decisions, run.snapshot()

    assert messages() == messages()
