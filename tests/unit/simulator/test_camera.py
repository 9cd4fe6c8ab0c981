from __future__ import annotations

import math

import numpy as np
import pytest

from services.simulator.camera import CEILING, FLOOR, WALL, CameraRig
from services.simulator.config import CameraConfig, CameraRigConfig
from services.simulator.core import Simulator
from worlds.maps import load_world
from worlds.scenario import Faults, Interval, Scenario

from .conftest import quiet_config


def test_intrinsics_and_extrinsics_of_the_default_rig(room4x3) -> None:
    frames = Simulator(room4x3, quiet_config(), start=(1.0, 1.0, 0.0)).camera_frames()
    assert [c.camera_name for c in frames.cameras] == ["front", "left", "right"]
    for cam in frames.cameras:
        assert cam.image.width_px == 96 and cam.image.height_px == 64
        assert cam.intrinsics.fx_px == pytest.approx(48.0 / math.tan(1.0))
        assert cam.intrinsics.fy_px == cam.intrinsics.fx_px
        assert (cam.intrinsics.cx_px, cam.intrinsics.cy_px) == (48.0, 32.0)
        assert cam.extrinsics.z_m == 0.25 and cam.hfov_rad == 2.0
    assert [round(c.extrinsics.yaw_rad, 6) for c in frames.cameras] == [0.0, round(2 * math.pi / 3, 6),
                                                                         round(-2 * math.pi / 3, 6)]
    assert frames.blackout is False and frames.tick == 0


@pytest.mark.parametrize("distance", [0.6, 1.5, 3.0])
def test_wall_at_known_distance_fills_the_expected_rows(room4x3, distance: float) -> None:
    # East wall face at x = 4.1; the front camera looks straight at it.
    cfg = CameraRigConfig(cameras=[CameraConfig(name="front")], width_px=96, height_px=64)
    rig = CameraRig(room4x3, cfg)
    x = 4.1 - distance
    dist, _, _, _ = rig.cast(x, 1.6, 0.0)
    centre = 48
    fx = 48.0 / math.tan(1.0)
    angle = math.atan((48 - centre - 0.5) / fx)
    assert dist[centre] == pytest.approx(distance / math.cos(angle), abs=1e-6)
    classes = rig.classify(x, 1.6, 0.0)[0][:, centre]
    top = 32 - fx * (2.0 - 0.25) / distance      # image row of the wall top (z = 2 m)
    bottom = 32 + fx * 0.25 / distance           # image row of the wall foot (z = 0)
    rows = np.arange(64) + 0.5
    inside = (rows > top + 0.5) & (rows < bottom - 0.5)
    outside_below = rows > bottom + 0.5
    outside_above = rows < top - 0.5
    assert np.all(classes[inside] == WALL)
    assert np.all(classes[outside_below] == FLOOR)
    assert np.all(classes[outside_above] == CEILING)


def test_wall_columns_follow_the_pinhole_model(room4x3) -> None:
    # Robot at (2.1, 1.6) facing east; a wall corner is at x = 4.1, y = 3.1 (1.5 m to the left).
    cfg = CameraRigConfig(cameras=[CameraConfig(name="front")], width_px=96, height_px=64)
    rig = CameraRig(room4x3, cfg)
    dist, _, u, x_facing = rig.cast(2.1, 1.6, 0.0)
    fx = 48.0 / math.tan(1.0)
    left, right = 48 - fx * (1.5 / 2.0), 48 + fx * (1.5 / 2.0)  # image columns of the two far corners
    cols = np.arange(96) + 0.5
    east = (cols > left + 0.5) & (cols < right - 0.5)
    side = (cols < left - 0.5) | (cols > right + 0.5)
    assert np.all(x_facing[east])                 # the east wall faces along x
    assert not np.any(x_facing[side])             # the north and south walls face along y
    assert np.allclose(dist[east] * np.cos(np.arctan((48 - cols[east]) / fx)), 2.0, atol=1e-6)


def test_objects_have_distinct_colours_and_lighting_scales() -> None:
    world = load_world("warehouse_large")
    base = CameraRig(world, CameraRigConfig())
    dim = CameraRig(world, CameraRigConfig(gain=0.5))
    pose = (1.38, -5.43, 1.48)
    a = base.render(*pose)
    b = dim.render(*pose)
    assert all(img.shape == (64, 96, 3) and img.dtype == np.uint8 for img in a)
    ratio = np.mean(np.stack(b)) / np.mean(np.stack(a))
    assert ratio == pytest.approx(0.5, abs=0.02)
    colours = {tuple(px) for img in a for px in img.reshape(-1, 3)[::7]}
    assert len(colours) > 50
    _, labels, _, _ = base.cast(*pose)
    assert len(set(labels.tolist())) >= 5


def test_camera_blackout_returns_black_images(room4x3) -> None:
    scenario = Scenario(faults=Faults(camera_blackout=[Interval(start_s=0.2, end_s=0.4)]))
    sim = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.0, 0.0))
    seen = []
    for _ in range(5):
        frames = sim.camera_frames()
        black = all(not any(c.image.data) for c in frames.cameras)
        seen.append((frames.blackout, black))
        sim.step(0.0, 0.0)
    assert seen == [(False, False), (False, False), (True, True), (True, True), (False, False)]


def test_rendering_is_a_function_of_the_pose(room4x3) -> None:
    a = Simulator(room4x3, quiet_config(), start=(1.0, 1.0, 0.3), seed=1).camera_images()
    b = Simulator(room4x3, quiet_config(), start=(1.0, 1.0, 0.3), seed=2).camera_images()
    c = Simulator(room4x3, quiet_config(), start=(1.2, 1.0, 0.3), seed=1).camera_images()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
