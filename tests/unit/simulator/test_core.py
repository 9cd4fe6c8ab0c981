from __future__ import annotations

import numpy as np
import pytest

from schemas.codec import encode
from services.simulator.config import SimulatorConfig
from services.simulator.core import Simulator
from services.simulator.errors import PoseError

COMMANDS = [(0.26, 0.0)] * 10 + [(0.1, 1.0)] * 10 + [(0.2, -0.5)] * 10


def run(seed: int, world: str = "warehouse_mini") -> list[bytes]:
    sim = Simulator.from_world(world, seed=seed)
    out = []
    for v, w in COMMANDS:
        out.extend(encode(m)[0] for m in sim.tick_messages())
        sim.step(v, w)
    out.append(encode(sim.camera_frames())[0])
    return out


def test_same_world_seed_and_commands_give_identical_streams() -> None:
    assert run(7) == run(7)


def test_another_seed_gives_another_stream() -> None:
    assert run(7) != run(8)


def test_messages_are_cached_per_tick_and_change_with_it() -> None:
    sim = Simulator.from_world("warehouse_mini", seed=0)
    a = sim.scan_message()
    assert sim.scan_message() is a and sim.tick_messages()[0] is a
    sim.step(0.0, 0.0)
    b = sim.scan_message()
    assert b.tick == 1 and b.ranges_m != a.ranges_m  # new noise draw
    assert sim.odometry_message().stamp_ns == 100_000_000


def test_truth_coverage_grows_and_stays_a_fraction() -> None:
    sim = Simulator.from_world("warehouse_small", seed=0)
    first = sim.truth_message()
    assert first.free_area_m2 == pytest.approx(71.9, rel=0.01)
    assert 0 < first.covered_m2 <= first.free_area_m2
    for _ in range(40):
        sim.step(0.26, 0.4)
    last = sim.truth_message()
    assert last.covered_m2 >= first.covered_m2
    assert 0 < last.reachable_area_m2 <= last.free_area_m2
    assert last.coverage_fraction == pytest.approx(last.covered_m2 / last.reachable_area_m2)
    assert last.distance_m == pytest.approx(40 * 0.1 * 0.26, rel=0.1)
    assert last.sim_time_s == pytest.approx(4.0)


def test_deferred_coverage_is_drawn_when_asked_for_and_measures_the_same() -> None:
    now, later = Simulator.from_world("warehouse_small", seed=0), Simulator.from_world("warehouse_small", seed=0)
    for k in range(30):
        now.step(0.26, 0.4)
        later.step(0.26, 0.4, defer_coverage=True)
        if k % 3 == 0:  # not asked at every tick: the next step draws the tick it skipped first
            continue
        covered = later.coverage.covered_cells
        assert later.scan_message().ranges_m == now.scan_message().ranges_m
        assert later.coverage.covered_cells == covered  # the scan does not draw it
        assert later.truth_message().covered_m2 == now.truth_message().covered_m2  # the truth does
    later.step(0.26, 0.4, defer_coverage=True)
    now.step(0.26, 0.4)
    assert np.array_equal(later.state()["coverage_seen"], now.state()["coverage_seen"])


def test_start_index_and_explicit_start() -> None:
    sim = Simulator.from_config(SimulatorConfig(world="warehouse_mini", start_index=2))
    assert sim.true_pose == pytest.approx((1.83, 6.32, -0.41))
    sim = Simulator.from_world("warehouse_mini", start=(0.13, 6.02, 0.5))
    assert sim.true_pose == pytest.approx((0.13, 6.02, 0.5))


def test_bad_poses_are_refused() -> None:
    with pytest.raises(PoseError):
        Simulator.from_world("warehouse_mini", start=(100.0, 0.0, 0.0))
    sim = Simulator.from_world("warehouse_mini")
    with pytest.raises(PoseError):
        sim.teleport(-3.6, 3.35, 0.0)


def test_non_finite_commands_stop_the_robot() -> None:
    sim = Simulator.from_world("warehouse_mini")
    pose = sim.true_pose
    sim.step(float("nan"), 0.0)
    assert sim.true_pose == pose and sim.tick == 1


def test_scan_ranges_are_float32_of_beam_count() -> None:
    sim = Simulator.from_world("warehouse_large")
    r = sim.scan_ranges()
    assert r.dtype == np.float32 and r.shape == (360,)
    assert np.all((r == 0) | ((r >= 0.12) & (r <= 12.0)))


def test_an_intervention_carries_the_robot_back_at_a_tick_of_simulated_time():
    """Before (issue 17, finding 7): the harness sent the teleport and it landed at whatever tick it arrived."""
    from services.simulator.config import InterventionConfig, SimulatorConfig
    from services.simulator.core import Simulator

    config = SimulatorConfig(world="warehouse_mini", interventions=InterventionConfig(enabled=True, no_progress_s=3.0))
    runs = []
    for _ in range(2):
        sim = Simulator.from_config(config)
        start = sim.true_pose
        for _ in range(5):
            sim.step(0.2, 0.0)
        sim.mark_reached()
        reached = sim.true_pose
        ticks = []
        for _ in range(60):  # spinning on the spot: no progress
            sim.step(0.0, 1.0)
            if sim.interventions and not ticks:
                ticks.append(sim.tick)
        assert sim.interventions >= 1 and sim.truth_message().interventions == sim.interventions
        assert sim.true_pose[:2] == pytest.approx(reached[:2]) and reached != start
        runs.append(ticks[0])
    assert runs[0] == runs[1] == 30  # three simulated seconds after the last progress (0.5 m): the start
