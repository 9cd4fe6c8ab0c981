"""Small hand-built worlds for the simulator unit tests."""

from __future__ import annotations

import numpy as np
import pytest

from services.simulator.config import LidarConfig, OdometryConfig, SimulatorConfig
from worlds.maps import World, world_from_grid

RES = 0.05


def room(cols: int = 80, rows: int = 60, *, wall: int = 2) -> np.ndarray:
    """A free rectangle of ``cols`` x ``rows`` cells surrounded by ``wall`` solid cells, origin (0, 0)."""
    solid = np.ones((rows + 2 * wall, cols + 2 * wall), dtype=bool)
    solid[wall:-wall, wall:-wall] = False
    return solid


def room_world(cols: int = 80, rows: int = 60, *, wall: int = 2) -> World:
    """``room`` as a world whose inner free area is x in [0.1, 0.1 + cols*0.05], y likewise."""
    return world_from_grid(room(cols, rows, wall=wall), resolution_m=RES, origin=(0.0, 0.0), name="room")


def quiet_config(**kwargs: object) -> SimulatorConfig:
    """A configuration without sensor or odometry noise."""
    base = {
        "lidar": LidarConfig(noise_std_m=0.0),
        "odometry": OdometryConfig(v_noise_frac=0.0, w_noise_frac=0.0),
    }
    base.update(kwargs)
    return SimulatorConfig(**base)


@pytest.fixture
def room4x3() -> World:
    """A 4 m x 3 m free room: free x in [0.1, 4.1], y in [0.1, 3.1]."""
    return room_world(80, 60)
