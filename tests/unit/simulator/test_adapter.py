from __future__ import annotations

import threading
import time

import pytest

from runtime.service import run_service
from schemas.motion import MoveResult, Twist
from schemas.simulator import CameraFrames, CameraRequest, LaserScan, Odometry, SimCommand, TruthState
from services.simulator.adapter import SPEC, SimulatorAdapter, build
from services.simulator.config import SimulatorConfig
from tests.fakes import FakeBus


def make(**kwargs: object) -> SimulatorAdapter:
    config = SimulatorConfig(world="warehouse_mini", **kwargs)
    spec, adapter = build(config, FakeBus())
    assert spec.name == "simulator"
    return adapter


def kinds(messages) -> list[tuple[str, int]]:
    return [(type(m).__name__, m.tick) for m in messages]


def test_spec_speaks_the_contract() -> None:
    assert SPEC.name == "simulator"
    assert set(SPEC.publishes) == {LaserScan, Odometry, TruthState}
    assert set(SPEC.subscribes) == {Twist, SimCommand, MoveResult}
    assert SPEC.serves == ((CameraRequest, CameraFrames),)
    assert LaserScan.key("tb3") == "cogmap/tb3/sim/scan/v1"


def test_lockstep_tick_protocol() -> None:
    adapter = make()
    assert kinds(adapter.on_start()) == [("LaserScan", 0), ("Odometry", 0), ("TruthState", 0)]
    assert kinds(adapter.handle(Twist(tick=0, v_mps=0.2, w_radps=0.0))) == [
        ("LaserScan", 1), ("Odometry", 1), ("TruthState", 1)]
    # A resent command for tick 0 and a command from the future are ignored.
    assert list(adapter.handle(Twist(tick=0, v_mps=0.2, w_radps=0.0))) == []
    assert list(adapter.handle(Twist(tick=5, v_mps=0.2, w_radps=0.0))) == []
    assert adapter.sim.tick == 1 and adapter.ignored_twists == 2
    assert kinds(adapter.handle(Twist(tick=1, v_mps=0.2, w_radps=0.0)))[0] == ("LaserScan", 2)


def test_a_lockstep_tick_sends_scan_and_odometry_before_it_draws_the_coverage() -> None:
    adapter = make()
    adapter.on_start()
    grew = 0
    for tick in range(30):
        stream = iter(adapter.handle(Twist(tick=tick, v_mps=0.26, w_radps=0.3)))
        covered = adapter.sim.coverage.covered_cells
        assert isinstance(next(stream), LaserScan) and isinstance(next(stream), Odometry)
        assert adapter.sim.coverage.covered_cells == covered  # motion has the tick already: coverage is truth only
        truth = next(stream)
        assert isinstance(truth, TruthState) and truth.covered_m2 == pytest.approx(adapter.sim.coverage.covered_m2)
        grew += adapter.sim.coverage.covered_cells > covered
    assert grew >= 5


def test_lockstep_republishes_the_current_tick_when_idle() -> None:
    adapter = make(republish_period_s=1.0)
    first = adapter.on_start()
    now = time.monotonic()
    assert list(adapter.on_idle(now)) == []
    again = list(adapter.on_idle(now + 1.5))
    assert kinds(again) == kinds(first)
    assert again[0] == first[0]  # the same tick's data, not a new draw
    assert adapter.sim.tick == 0


def test_camera_query_and_teleport() -> None:
    adapter = make()
    adapter.on_start()
    frames = adapter.serve(CameraRequest())
    assert isinstance(frames, CameraFrames) and len(frames.cameras) == 3 and frames.tick == 0
    out = adapter.handle(SimCommand(command_id=1, kind="teleport", true_x_m=0.13, true_y_m=6.02, true_yaw_rad=0.0))
    truth = [m for m in out if isinstance(m, TruthState)][0]
    assert (truth.true_x_m, truth.true_y_m, truth.tick) == (pytest.approx(0.13), pytest.approx(6.02), 0)
    # Repeated command ids and poses inside obstacles are refused without an exception.
    assert list(adapter.handle(SimCommand(command_id=1, kind="teleport", true_x_m=1.0, true_y_m=6.0,
                                          true_yaw_rad=0.0))) == []
    assert list(adapter.handle(SimCommand(command_id=2, kind="teleport", true_x_m=-3.6, true_y_m=3.35,
                                          true_yaw_rad=0.0))) == []


def test_realtime_steps_on_the_wall_clock_with_the_latest_twist() -> None:
    adapter = make(clock="realtime", speed_factor=2.0)
    adapter.on_start()
    t0 = 1000.0
    assert list(adapter.on_idle(t0)) == []
    assert list(adapter.handle(Twist(tick=99, v_mps=0.2, w_radps=0.0))) == []
    out = list(adapter.on_idle(t0 + 0.16))  # 0.05 s per tick at 2x: three ticks due
    assert [m.tick for m in out if isinstance(m, LaserScan)] == [1, 2, 3]


def test_run_service_with_fake_bus_drives_ticks() -> None:
    bus = FakeBus()
    spec, adapter = build(SimulatorConfig(world="warehouse_mini"), bus)
    stop, ready = threading.Event(), threading.Event()
    thread = threading.Thread(target=run_service, args=(bus, spec, adapter),
                              kwargs={"stop": stop, "ready": ready.set}, daemon=True)
    thread.start()
    assert ready.wait(10)
    try:
        for k in range(5):
            deadline = time.monotonic() + 10
            while not any(o.tick == k for o in bus.of_type(Odometry)):
                assert time.monotonic() < deadline, f"tick {k} never published"
                time.sleep(0.005)
            bus.inject(Twist(tick=k, v_mps=0.2, w_radps=0.1))
        deadline = time.monotonic() + 10
        while not any(o.tick == 5 for o in bus.of_type(TruthState)):
            assert time.monotonic() < deadline
            time.sleep(0.005)
        reply = bus.ask(CameraRequest())
        deadline = time.monotonic() + 10
        while reply.message is None:
            assert time.monotonic() < deadline
            time.sleep(0.005)
        assert isinstance(reply.message, CameraFrames)
    finally:
        stop.set()
        thread.join(5)
    ticks = [s.tick for s in bus.of_type(LaserScan)]
    assert ticks == sorted(ticks) and max(ticks) == 5
    assert "simulator" not in bus.alive
