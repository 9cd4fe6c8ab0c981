"""Perception with whatever cameras the rig has: one 90-degree camera (a partial panorama), or none."""

import math

import numpy as np
import pytest

from schemas.base import Image
from schemas.mission import Mission, MissionKind
from schemas.simulator import CameraExtrinsics, CameraFrames, CameraImage, CameraIntrinsics, CameraRequest
from services.perception.adapter import PerceptionHandler
from services.perception.config import PerceptionConfig, ViewMemoryConfig
from services.perception.panorama import PinholeCamera, panorama_from_frames
from services.perception.views import ViewMemory
from tests.fakes import FakeBus

from .conftest import HEIGHT, WIDTH, SyntheticRig, aisle_segments, cast_ranges, make_scan, textured_scene
from .test_adapter import Clock, _odom, _result

FX_90 = (WIDTH / 2) / math.tan(math.pi / 4)


class OneCamera(SyntheticRig):
    """One 90-degree camera looking ahead."""

    def __init__(self) -> None:
        self.cameras = [PinholeCamera(WIDTH, HEIGHT, FX_90, FX_90, (WIDTH - 1) / 2, (HEIGHT - 1) / 2)]

    def frames(self, scene, robot_yaw, *, tick=0, blackout=False) -> CameraFrames:
        (img,) = self.render(scene, robot_yaw)
        cam = self.cameras[0]
        bgr = np.repeat(img[:, :, None], 3, axis=2)
        return CameraFrames(tick=tick, blackout=blackout, cameras=[CameraImage(
            camera_name="front", image=Image(width_px=WIDTH, height_px=HEIGHT, encoding="bgr8", data=bgr.tobytes()),
            intrinsics=CameraIntrinsics(fx_px=cam.fx_px, fy_px=cam.fy_px, cx_px=cam.cx_px, cy_px=cam.cy_px),
            extrinsics=CameraExtrinsics(yaw_rad=0.0), hfov_rad=math.pi / 2)])


class Scene:
    """What the fake simulator shows: a rig, the scene of a place and the robot's yaw."""

    def __init__(self, rig: SyntheticRig | None) -> None:
        self.rig, self.place, self.yaw = rig, 1, 0.0

    def frames(self, _request) -> CameraFrames:
        if self.rig is None:
            return CameraFrames(tick=0, cameras=[])
        return self.rig.frames(textured_scene(self.place), self.yaw)


def _handler(rig: SyntheticRig | None, tmp_path) -> tuple[PerceptionHandler, Scene]:
    bus = FakeBus()
    scene = Scene(rig)
    bus.replies[CameraRequest] = scene.frames
    return PerceptionHandler(PerceptionConfig(state_dir=str(tmp_path)), bus, clock=Clock()), scene


def _aisle_scan(x: float, yaw: float, tick: int):
    return make_scan(cast_ranges(aisle_segments(), x, 0.0, yaw), tick=tick)


def _move(handler: PerceptionHandler, scene: Scene, *, tick: int, x: float, yaw: float):
    scene.yaw = yaw
    handler.handle(_result(tick=tick, yaw=yaw))
    handler.handle(_odom(tick, yaw=yaw))
    handler.handle(_aisle_scan(x, yaw, tick))
    (obs,) = handler.handle(_odom(tick + 1, yaw=yaw))
    return obs


def test_one_camera_makes_a_partial_panorama_that_fills_the_canvas():
    one = OneCamera()
    pano = panorama_from_frames(one.frames(textured_scene(1), 0.0), config=PerceptionConfig().panorama)
    full = panorama_from_frames(SyntheticRig().frames(textured_scene(1), 0.0), config=PerceptionConfig().panorama)
    assert pano.shape == full.shape == (48, 256)
    # The camera's quarter of the canvas (around azimuth 0, the centre columns) shows what the full rig shows.
    centre = slice(128 - 24, 128 + 24)
    assert np.abs(pano[8:40, centre].astype(int) - full[8:40, centre].astype(int)).mean() < 4.0


def test_one_camera_gives_views_that_are_found_again(tmp_path):
    handler, scene = _handler(OneCamera(), tmp_path)
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    handler.handle(_odom(0))
    (obs0,) = handler.handle(_aisle_scan(0.2, 0.0, tick=0))
    assert (obs0.view_id, obs0.is_new_view) == (0, True)
    scene.place = 2
    obs1 = _move(handler, scene, tick=20, x=3.0, yaw=0.0)
    assert (obs1.view_id, obs1.is_new_view) == (1, True)
    scene.place = 1
    obs2 = _move(handler, scene, tick=40, x=0.25, yaw=0.05)
    assert (obs2.view_id, obs2.is_new_view, obs2.view_count) == (0, False, 2)
    assert len(handler.looks) == 3, "a partial panorama is a look too"


def test_no_camera_gives_views_of_the_range_profile_alone(tmp_path):
    handler, scene = _handler(None, tmp_path)
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    handler.handle(_odom(0))
    (obs0,) = handler.handle(_aisle_scan(0.2, 0.0, tick=0))
    assert (obs0.view_id, obs0.is_new_view, obs0.view_count) == (0, True, 1)
    assert obs0.match_score == 0.0
    obs1 = _move(handler, scene, tick=20, x=1.2, yaw=1.0)  # the same racks 1 m on: other ranges
    assert (obs1.view_id, obs1.is_new_view) == (1, True)
    obs2 = _move(handler, scene, tick=40, x=0.25, yaw=-2.0)  # back, another heading
    assert (obs2.view_id, obs2.is_new_view, obs2.view_count) == (0, False, 2)
    assert obs2.match_score >= ViewMemoryConfig().profile_view_threshold
    assert len(handler.looks) == 0, "no camera, no looks"
    restarted, _ = _handler(None, tmp_path)
    assert len(restarted.memory) == 2 and restarted.memory.has_profile(1)


def test_a_profile_view_matches_within_the_heading_window_only():
    memory = ViewMemory(ViewMemoryConfig(), height_px=48, width_px=256)
    profile = np.linspace(1.0, 6.0, 256, dtype=np.float32)
    assert memory.observe_profile(profile).is_new_view
    turned = memory.match_profile(np.roll(profile, 5))
    assert turned.view_id == 0 and turned.shift_px == -5 and turned.score == pytest.approx(1.0, abs=0.02)
    assert memory.match_profile(np.roll(profile, 128)).view_id == -1, "half a turn is beyond odometry's drift"
    assert memory.observe_profile(np.full(256, np.nan, np.float32)).view_id == -1, "an empty profile is no view"
    assert len(memory) == 1
