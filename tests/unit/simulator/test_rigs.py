"""The simulator renders exactly the robot's rig: lidar field of view and beams, cameras, coverage."""

import math

import numpy as np
import pytest

from schemas.rig import RIGS
from services.simulator.config import SimulatorConfig
from services.simulator.core import Simulator
from services.simulator.errors import NoCameraError
from services.simulator.pictures import goal_picture

from .conftest import room_world


def _sim(rig: str, world, pose=(2.0, 1.5, 0.0), **extra) -> Simulator:
    config = SimulatorConfig.model_validate({"body": {"rig": rig}, "lidar": {"noise_std_m": 0.0}, **extra})
    return Simulator(world, config, start=pose)


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_the_scan_and_the_frames_are_the_rigs(room4x3, rig):
    spec = RIGS[rig]
    sim = _sim(rig, room4x3)
    scan = sim.scan_message()
    assert scan.beam_count == spec.lidar.beam_count == len(sim.scan_ranges())
    span = (scan.beam_count - 1) * scan.angle_increment_rad
    if spec.lidar.full_circle:
        assert scan.angle_min_rad == 0.0 and scan.angle_increment_rad == pytest.approx(2 * math.pi / scan.beam_count)
    else:
        assert span == pytest.approx(spec.lidar.fov_rad)
        assert scan.angle_min_rad == pytest.approx(-spec.lidar.fov_rad / 2)
    frames = sim.camera_frames()
    assert [c.camera_name for c in frames.cameras] == [c.name for c in spec.camera_list]
    assert [c.hfov_rad for c in frames.cameras] == [c.hfov_rad for c in spec.camera_list]
    assert all((c.image.width_px, c.image.height_px) == (spec.width_px, spec.height_px) for c in frames.cameras)


def test_a_270_degree_lidar_sees_nothing_behind(room4x3):
    # The robot at x = 2.0 faces +x: the west wall (x = 0.1) is behind it, the east wall (4.1) ahead.
    sim = _sim("forward", room4x3)
    scan = sim.scan_message()
    angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(scan.beam_count)
    assert np.abs(angles).max() == pytest.approx(math.radians(135))
    ranges = sim.scan_ranges()
    assert ranges[np.argmin(np.abs(angles))] == pytest.approx(2.1, abs=0.01)


def test_a_fan_covers_less_than_a_full_turn_and_nothing_behind_it():
    world = room_world(300, 40)  # 15 m x 2 m: a corridor along x
    pose = (7.5, 1.1, 0.0)
    full, fan = _sim("lidar_only", world, pose), _sim("forward", world, pose)
    assert fan.truth_message().covered_m2 < 0.8 * full.truth_message().covered_m2
    seen = fan.coverage.seen
    r, c = world.cell_of(2.0, 1.1)
    assert seen[r, c] == 0 and full.coverage.seen[r, c] == 1, "5.5 m behind the fan lidar is not seen"
    r, c = world.cell_of(13.0, 1.1)
    assert seen[r, c] == 1


def test_a_fan_lidar_has_the_ceiling_of_the_same_spacing_all_around(room4x3):
    assert _sim("forward", room4x3).ceiling_key() == _sim("tb3", room4x3).ceiling_key()


def test_a_rig_without_cameras_replies_with_no_frames_and_takes_no_picture(room4x3):
    sim = _sim("lidar_only", room4x3)
    frames = sim.camera_frames()
    assert frames.cameras == [] and frames.blackout is False
    assert sim.camera_images() == []
    with pytest.raises(NoCameraError, match="no camera"):
        goal_picture(sim)


def test_a_360_degree_camera_renders_its_sections(room4x3):
    config = SimulatorConfig.model_validate({"body": {"rig": {"name": "ring", "panoramic": True}}})
    frames = Simulator(room4x3, config, start=(2.0, 1.5, 0.0)).camera_frames()
    assert [c.camera_name for c in frames.cameras] == ["pano0", "pano1", "pano2", "pano3"]
    assert all(any(c.image.data) for c in frames.cameras)
