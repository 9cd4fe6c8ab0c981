"""Sensor rigs: shipped rigs by name, overrides, compose files, and one-line errors for a bad rig."""

import math
from pathlib import Path

import pytest
from pydantic import ValidationError

from runtime.compose import load_compose
from schemas.errors import ConfigError
from schemas.rig import RIGS, CameraSpec, SensorRig, rig_named
from schemas.robot import RobotBody
from services.perception.config import PerceptionConfig
from services.simulator.config import SimulatorConfig


def test_the_shipped_rigs():
    assert sorted(RIGS) == ["forward", "lidar_only", "tb3"]
    tb3, forward, bare = RIGS["tb3"], RIGS["forward"], RIGS["lidar_only"]
    assert tb3.lidar.full_circle and tb3.lidar.beam_count == 360 and len(tb3.cameras) == 3
    assert forward.lidar.fov_rad == pytest.approx(math.radians(270)) and not forward.lidar.full_circle
    assert forward.lidar.angle_increment_rad == pytest.approx(math.radians(1.0))
    assert forward.lidar.full_circle_beams == 360
    assert [(c.name, c.hfov_rad) for c in forward.cameras] == [("front", pytest.approx(math.pi / 2))]
    assert bare.lidar.full_circle and bare.camera_list == ()
    assert RobotBody().rig == tb3, "the default body is the paper's robot"


def test_a_rig_by_name_and_with_overrides():
    assert RobotBody(rig="forward").rig == RIGS["forward"]
    body = RobotBody.model_validate({"rig": {"name": "forward", "lidar": {"noise_std_m": 0.0}}})
    assert body.rig.lidar.noise_std_m == 0.0 and body.rig.lidar.beam_count == 271 and len(body.rig.cameras) == 1
    unnamed = RobotBody.model_validate({"rig": {"cameras": []}})
    assert unnamed.rig.name == "tb3" and unnamed.rig.cameras == () and unnamed.rig.lidar == RIGS["tb3"].lidar
    own = RobotBody.model_validate({"rig": {"name": "mine", "lidar": {"fov_rad": 3.0, "beam_count": 100}}})
    assert own.rig.name == "mine" and own.rig.cameras == ()
    assert RobotBody.model_validate(body.model_dump()) == body, "a dumped body validates to itself"


def test_a_360_degree_camera_is_a_ring_of_sections():
    rig = SensorRig(name="ring", panoramic=True)
    sections = rig.camera_list
    assert len(sections) == 4 and sum(c.hfov_rad for c in sections) > 2 * math.pi
    with pytest.raises(ValidationError, match="not both"):
        SensorRig(panoramic=True, cameras=(CameraSpec(name="front"),))


def test_a_bad_rig_name_says_which_rigs_there_are():
    with pytest.raises(ValueError, match=r"no rig 'nope' \(one of: forward, lidar_only, tb3\)"):
        rig_named("nope")


def test_the_compose_robot_table_names_a_rig_with_overrides(tmp_path: Path):
    path = tmp_path / "c.toml"
    path.write_text('[robot]\nrig = "forward"\n[services.simulator]\n[services.perception]\n')
    compose = load_compose(path)
    sim = SimulatorConfig.model_validate(compose.params_of("simulator"))
    assert sim.lidar.fov_rad == pytest.approx(math.radians(270)) and sim.lidar.beam_count == 271
    assert [c.name for c in sim.camera.cameras] == ["front"]
    assert PerceptionConfig.model_validate(compose.params_of("perception")).body.rig.name == "forward"
    path.write_text('[robot.rig]\nname = "lidar_only"\n[robot.rig.lidar]\nrange_max_m = 8.0\n'
                    '[services.simulator]\n')
    sim = SimulatorConfig.model_validate(load_compose(path).params_of("simulator"))
    assert sim.lidar.range_max_m == 8.0 and sim.camera.cameras == []


def test_a_bad_rig_in_a_compose_file_is_one_line(tmp_path: Path):
    path = tmp_path / "c.toml"
    path.write_text('[robot]\nrig = "hexapod"\n')
    with pytest.raises(ConfigError) as err:
        load_compose(path)
    assert "no rig 'hexapod'" in str(err.value) and "\n" not in str(err.value)
    path.write_text('[robot.rig]\nname = "forward"\n[robot.rig.lidar]\nfov_rad = 9.0\n')
    with pytest.raises(ConfigError) as err:
        load_compose(path)
    assert "fov_rad" in str(err.value) and "\n" not in str(err.value)


def test_the_simulators_own_lidar_keys_win_over_the_rig():
    sim = SimulatorConfig.model_validate({"body": {"rig": "forward"}, "lidar": {"noise_std_m": 0.0}})
    assert sim.lidar.noise_std_m == 0.0 and sim.lidar.beam_count == 271
    assert SimulatorConfig().lidar.beam_count == 360 and len(SimulatorConfig().camera.cameras) == 3


def test_camera_frames_of_a_rig_without_cameras_cross_the_wire():
    from schemas.codec import decode, encode, encoding_for
    from schemas.simulator import CameraFrames

    empty = CameraFrames(tick=3, cameras=[])
    payload, encoding = encode(empty)
    assert encoding == encoding_for(CameraFrames)
    assert decode(payload, encoding, CameraFrames) == empty
