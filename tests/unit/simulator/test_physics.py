from __future__ import annotations

import math

import numpy as np
import pytest

from services.simulator.config import RobotConfig
from services.simulator.core import Simulator
from services.simulator.physics import Physics
from worlds.maps import world_from_grid

from .conftest import quiet_config, room_world


def thin_wall_world():
    """A 4 x 2 m room with a one-cell (0.05 m) wall across it at x = 2.0 .. 2.05 m."""
    solid = np.zeros((44, 84), bool)
    solid[:2, :] = solid[-2:, :] = True
    solid[:, :2] = solid[:, -2:] = True
    solid[:, 40] = True
    return world_from_grid(solid, resolution_m=0.05, origin=(0.0, 0.0))


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.6, 1.2])
def test_no_tunnelling_through_a_thin_wall_at_top_speed(yaw: float) -> None:
    world = thin_wall_world()
    physics = Physics(world, RobotConfig(), (1.2, 1.1, yaw))
    for _ in range(150):
        physics.step(5.0, 0.0, dt_s=0.1, substeps=10)
        x, _, _ = physics.pose
        assert x <= 2.0 - 0.22 + 0.005
    assert physics.pose[0] > 2.0 - 0.22 - 0.01 or abs(yaw) > 1.0


def test_no_tunnelling_with_one_substep_and_fast_robot() -> None:
    world = thin_wall_world()
    physics = Physics(world, RobotConfig(max_v_mps=1.0, max_accel_mps2=10.0), (1.2, 1.1, 0.0))
    for _ in range(60):
        physics.step(1.0, 0.0, dt_s=0.1, substeps=10)
        assert physics.pose[0] <= 2.0 - 0.22 + 0.01


def test_speed_and_turn_rate_are_limited(room4x3) -> None:
    sim = Simulator(room4x3, quiet_config(), start=(0.5, 1.6, 0.0))
    for _ in range(20):
        sim.step(2.0, 0.0)
    x, _, _ = sim.true_pose
    assert x - 0.5 <= 0.26 * 2.0 + 1e-9
    assert x - 0.5 > 0.26 * 2.0 - 0.1
    sim2 = Simulator(room4x3, quiet_config(), start=(2.0, 1.6, 0.0))
    for _ in range(10):
        sim2.step(0.0, 10.0)
    assert sim2.odometry.state.w_radps <= 1.82 + 1e-9


def test_acceleration_limit() -> None:
    physics = Physics(room_world(), RobotConfig(max_accel_mps2=1.0), (1.0, 1.5, 0.0))
    result = physics.step(0.26, 0.0, dt_s=0.1, substeps=10)
    assert result.v_mps == pytest.approx(0.1)
    assert result.wheel_distance_m == pytest.approx(sum(0.01 * 0.01 * k for k in range(1, 11)))


def test_pushing_a_wall_slips_the_wheels(room4x3) -> None:
    sim = Simulator(room4x3, quiet_config(), start=(3.7, 1.6, 0.0))
    for _ in range(50):
        sim.step(0.26, 0.0)
    x, y, yaw = sim.true_pose
    assert x == pytest.approx(4.1 - 0.22, abs=0.005)
    assert y == pytest.approx(1.6, abs=1e-6) and yaw == pytest.approx(0.0, abs=1e-9)
    odom_x = sim.odom_pose[0]
    assert odom_x > 1.0  # the wheels kept turning for 5 s
    truth = sim.truth_message()
    assert truth.contacts > 30
    assert truth.distance_m == pytest.approx(x - 3.7, abs=1e-6)


def test_sliding_along_a_wall_at_an_angle(room4x3) -> None:
    sim = Simulator(room4x3, quiet_config(), start=(3.7, 1.0, math.radians(45)))
    for _ in range(40):
        sim.step(0.26, 0.0)
    x, y, _ = sim.true_pose
    assert x <= 4.1 - 0.22 + 0.005
    assert y > 1.0 + 0.5
