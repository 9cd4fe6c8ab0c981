"""A restarted simulator goes on from its checkpoint: tick, true pose, odometry, distance, coverage."""

import pytest

from schemas.errors import ServiceFailure
from schemas.motion import Twist
from services.simulator.adapter import SimulatorAdapter, build
from services.simulator.config import SimulatorConfig
from tests.fakes import FakeBus


def drive(adapter: SimulatorAdapter, ticks: int, v: float = 0.2, w: float = 0.3) -> None:
    for _ in range(ticks):
        list(adapter.handle(Twist(tick=adapter.sim.tick, v_mps=v, w_radps=w)))  # published, as the runtime does


def test_restart_resumes_tick_pose_odometry_and_coverage(tmp_path):
    config = SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path), checkpoint_every_ticks=5)
    _, first = build(config, FakeBus())
    drive(first, 40)
    saved_truth = first.sim.truth_message()
    saved_odom = first.sim.odom_pose
    first.on_stop()

    _, second = build(config, FakeBus())
    assert second.sim.tick == 40
    assert second.sim.true_pose == pytest.approx(first.sim.true_pose)
    assert second.sim.odom_pose == pytest.approx(saved_odom)
    truth = second.sim.truth_message()
    assert truth.distance_m == pytest.approx(saved_truth.distance_m)
    assert truth.covered_m2 == pytest.approx(saved_truth.covered_m2, abs=0.05)


def test_a_kill_loses_at_most_one_checkpoint_period(tmp_path):
    config = SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path), checkpoint_every_ticks=5)
    _, first = build(config, FakeBus())
    drive(first, 23)  # no on_stop: as after SIGKILL
    _, second = build(config, FakeBus())
    assert second.sim.tick == 20
    assert second.sim.truth_message().distance_m <= first.sim.truth_message().distance_m


def test_a_ticks_checkpoint_is_written_after_its_scan_and_odometry_went_out(tmp_path):
    from services.simulator import checkpoint

    _, adapter = build(SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path), checkpoint_every_ticks=1),
                       FakeBus())
    drive(adapter, 3)
    stream = iter(adapter.handle(Twist(tick=3, v_mps=0.2, w_radps=0.3)))
    assert [type(next(stream)).__name__ for _ in range(3)] == ["LaserScan", "Odometry", "TruthState"]
    assert checkpoint.load(tmp_path)["tick"] == 3  # motion has tick 4 and is at work: the disk waits
    assert list(stream) == []
    assert checkpoint.load(tmp_path)["tick"] == 4


def test_a_damaged_checkpoint_is_set_aside_and_the_previous_one_used(tmp_path):
    """Before: a damaged checkpoint was ignored and the robot silently put back at its start."""
    config = SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path), checkpoint_every_ticks=5)
    _, first = build(config, FakeBus())
    drive(first, 12)  # checkpoints at ticks 5 and 10
    state = tmp_path / "simulator.json"
    state.write_bytes(state.read_bytes()[:-7])  # truncated
    _, second = build(config, FakeBus())
    assert second.sim.tick == 5
    assert (tmp_path / "simulator.json.damaged").exists()


def test_no_intact_checkpoint_stops_the_simulator_with_one_line(tmp_path):
    (tmp_path / "simulator.json").write_text("{not json")
    with pytest.raises(ServiceFailure, match="cannot be read.*move it aside"):
        build(SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path)), FakeBus())


def test_a_full_disk_stops_the_simulator(tmp_path, monkeypatch):
    import errno

    from services.simulator import checkpoint

    _, adapter = build(SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path), checkpoint_every_ticks=5),
                       FakeBus())

    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(checkpoint, "save", full)
    with pytest.raises(ServiceFailure, match=r"No space left on device \(ENOSPC\)"):
        drive(adapter, 5)


def test_a_checkpoint_of_another_world_is_refused(tmp_path):
    config = SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path))
    _, first = build(config, FakeBus())
    drive(first, 5)
    first.on_stop()
    _, other = build(SimulatorConfig(world="warehouse_small", state_dir=str(tmp_path)), FakeBus())
    assert other.sim.tick == 0


def test_the_start_pose_survives_a_restart_and_is_in_the_truth(tmp_path):
    """A viewer joining mid-run places the believed frame by the start pose the truth carries."""
    config = SimulatorConfig(world="warehouse_mini", state_dir=str(tmp_path), start_index=0)
    _, first = build(config, FakeBus())
    start = first.sim.true_pose
    drive(first, 20)
    first.on_stop()
    truth = first.sim.truth_message()
    assert (truth.start_x_m, truth.start_y_m, truth.start_yaw_rad) == pytest.approx(start)

    # restarted with another configured start: the run's own start still stands
    _, second = build(config.model_copy(update={"start_index": 1}), FakeBus())
    assert second.sim.tick == 20
    truth = second.sim.truth_message()
    assert (truth.start_x_m, truth.start_y_m, truth.start_yaw_rad) == pytest.approx(start)
