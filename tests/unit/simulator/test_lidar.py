from __future__ import annotations

import math

import numpy as np
import pytest

from services.simulator.config import LidarConfig
from services.simulator.core import Simulator
from worlds.scenario import ObstacleSpec, Scenario

from .conftest import quiet_config


def beam(angle_deg: int) -> int:
    return angle_deg % 360


def test_ranges_match_hand_computed_distances(room4x3) -> None:
    # Free room x in [0.1, 4.1], y in [0.1, 3.1]; robot at (1.0, 1.0), heading 0.
    sim = Simulator(room4x3, quiet_config(), start=(1.0, 1.0, 0.0))
    r = sim.scan_ranges()
    assert r[beam(0)] == pytest.approx(3.1, abs=1e-5)
    assert r[beam(90)] == pytest.approx(2.1, abs=1e-5)
    assert r[beam(180)] == pytest.approx(0.9, abs=1e-5)
    assert r[beam(270)] == pytest.approx(0.9, abs=1e-5)
    assert r[beam(225)] == pytest.approx(0.9 * math.sqrt(2), abs=1e-5)
    # 30 degrees: hits the north wall? tan(30)*3.1 = 1.79 < 2.1, so the east wall at 3.1/cos(30).
    assert r[beam(30)] == pytest.approx(3.1 / math.cos(math.radians(30)), abs=1e-5)
    assert r[beam(60)] == pytest.approx(2.1 / math.sin(math.radians(60)), abs=1e-5)


def test_ranges_turn_with_the_robot(room4x3) -> None:
    sim = Simulator(room4x3, quiet_config(), start=(1.0, 1.0, math.pi / 2))
    r = sim.scan_ranges()
    assert r[0] == pytest.approx(2.1, abs=1e-5)   # beam 0 now looks north
    assert r[90] == pytest.approx(0.9, abs=1e-5)  # beam 90 looks west


def test_no_return_reads_range_max_and_too_close_reads_zero(room4x3) -> None:
    cfg = quiet_config(lidar=LidarConfig(noise_std_m=0.0, range_min_m=0.3, range_max_m=1.0))
    sim = Simulator(room4x3, cfg, start=(0.35, 1.6, 0.0))
    r = sim.scan_ranges()
    assert r[0] == pytest.approx(1.0)       # east wall is 3.75 m away
    assert r[180] == pytest.approx(0.0)      # west wall at 0.25 m < range_min
    msg = sim.scan_message()
    assert msg.beam_count == 360 and msg.range_max_m == 1.0 and msg.angle_increment_rad == pytest.approx(
        2 * math.pi / 360)


def test_noise_has_the_configured_sigma(room4x3) -> None:
    sim = Simulator(room4x3, quiet_config(lidar=LidarConfig(noise_std_m=0.01)), start=(1.0, 1.0, 0.0))
    errors = []
    for _ in range(20):
        errors.append(sim.scan_ranges().astype(np.float64) - sim.true_ranges())
        sim.step(0.0, 0.0)
    assert np.std(np.concatenate(errors)) == pytest.approx(0.01, rel=0.1)


@pytest.mark.parametrize("fraction", [0.0, 0.3, 1.0])
def test_dropout_beams_read_zero(room4x3, fraction: float) -> None:
    cfg = quiet_config(lidar=LidarConfig(noise_std_m=0.0, dropout_fraction=fraction))
    sim = Simulator(room4x3, cfg, start=(1.0, 1.0, 0.0))
    zeros = np.mean(sim.scan_ranges() == 0.0)
    assert zeros == pytest.approx(fraction, abs=0.08)


def test_lidar_invisible_obstacle_blocks_the_robot_not_the_beams(room4x3) -> None:
    scenario = Scenario(obstacles=[ObstacleSpec(id="glass", size_m=(0.1, 1.0), pose=(2.0, 1.6, 0.0),
                                                lidar_visible=False)])
    sim = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.6, 0.0))
    assert sim.scan_ranges()[0] == pytest.approx(3.1, abs=1e-5)
    for _ in range(80):
        sim.step(0.26, 0.0)
    assert sim.true_pose[0] == pytest.approx(1.95 - 0.22, abs=0.005)
    assert sim.truth_message().contacts > 0


def test_visible_obstacle_is_seen(room4x3) -> None:
    scenario = Scenario(obstacles=[ObstacleSpec(id="box", size_m=(0.1, 1.0), pose=(2.0, 1.6, 0.0))])
    sim = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.6, 0.0))
    assert sim.scan_ranges()[0] == pytest.approx(0.95, abs=1e-5)
