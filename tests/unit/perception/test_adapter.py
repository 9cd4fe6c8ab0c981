import shutil
import threading

import numpy as np
import pytest

from runtime.service import run_service
from schemas.base import Pose2D
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation, ViewMatch, ViewQuery
from schemas.simulator import CameraFrames, CameraRequest, Odometry
from services.perception.adapter import SPEC, PerceptionHandler, build
from services.perception.config import PerceptionConfig
from services.perception.panorama import array_to_image
from tests.fakes import FakeBus

from .conftest import aisle_segments, cast_ranges, make_scan, textured_scene


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class World:
    """What the fake simulator shows: the scene of the place the robot is at, and its yaw."""

    def __init__(self, rig) -> None:
        self.rig = rig
        self.place = 1
        self.yaw = 0.0
        self.blackout = False
        self.requests = 0

    def frames(self, _request) -> CameraFrames:
        self.requests += 1
        return self.rig.frames(textured_scene(self.place), self.yaw, blackout=self.blackout)


def _result(tick: int, yaw: float = 0.0, goal_id: int | None = None) -> MoveResult:
    pose = Pose2D(x_m=0.5, y_m=0.0, yaw_rad=yaw)
    return MoveResult(goal_id=tick if goal_id is None else goal_id, status=MoveStatus.REACHED, action=0,
                      target_place_id=-1,
                      start_odom=Pose2D(x_m=0.0, y_m=0.0), final_odom=pose, believed_dx_m=0.5, believed_dy_m=0.0,
                      believed_dyaw_rad=0.0, distance_m=0.5, duration_s=2.0, tick=tick)


def _odom(tick: int, yaw: float = 0.0) -> Odometry:
    return Odometry(tick=tick, odom_x_m=0.5, odom_y_m=0.0, odom_yaw_rad=yaw, v_mps=0.0, w_radps=0.0)


@pytest.fixture
def setup(rig, tmp_path):
    bus = FakeBus()
    world = World(rig)
    bus.replies[CameraRequest] = world.frames
    clock = Clock()
    config = PerceptionConfig(state_dir=str(tmp_path))
    return bus, world, clock, PerceptionHandler(config, bus, clock=clock), config


def test_mission_then_moves_publish_ordered_observations(setup):
    bus, world, clock, handler, _ = setup
    assert list(handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))) == []
    handler.handle(_odom(0))
    (obs0,) = handler.handle(make_scan(np.full(360, 3.0), tick=0))
    assert world.requests == 1
    assert isinstance(obs0, Observation)
    assert (obs0.step, obs0.view_id, obs0.is_new_view, obs0.move, obs0.view_count) == (0, 0, True, None, 1)
    assert len(obs0.sector_free_m) == 12 and min(obs0.sector_free_m) > 2.9
    # A repeated mission id is ignored; a stop mission takes no look.
    assert list(handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))) == []
    assert list(handler.handle(Mission(mission_id=9, kind=MissionKind.STOP))) == []
    assert world.requests == 1

    world.place, world.yaw = 2, 1.0
    result = _result(tick=20, yaw=1.0)
    assert list(handler.handle(result)) == []  # waits for the scan of tick 20
    assert list(handler.handle(make_scan(np.full(360, 3.0), tick=19))) == []
    handler.handle(_odom(20, yaw=1.0))
    assert list(handler.handle(make_scan(np.full(360, 1.0), tick=20))) == []  # ... and for the robot's rest
    assert world.requests == 1, "the frames are taken once the robot rests, not when the result arrives"
    (obs1,) = handler.handle(_odom(21, yaw=1.0))
    assert world.requests == 2
    assert (obs1.step, obs1.view_id, obs1.is_new_view, obs1.tick) == (1, 1, True, 20)
    assert obs1.move == result and obs1.odom.yaw_rad == pytest.approx(1.0)
    assert max(obs1.sector_free_m) < 1.01

    world.place, world.yaw = 1, -2.0
    # the sensors of tick 40 and of the next tick arrive before the result: the observation takes tick 40's
    handler.handle(make_scan(np.full(360, 3.0), tick=40))
    handler.handle(_odom(40, yaw=-2.0))
    handler.handle(make_scan(np.full(360, 1.0), tick=41))
    handler.handle(_odom(41, yaw=-2.0))
    (obs2,) = handler.handle(_result(tick=40, yaw=-2.0))
    assert obs2.tick == 40 and min(obs2.sector_free_m) > 2.9
    assert (obs2.step, obs2.view_id, obs2.is_new_view, obs2.view_count) == (2, 0, False, 2)
    assert obs2.match_score > 0.9 and abs(obs2.heading_offset_rad) < 0.05


def _aisle_scan(x: float, yaw: float, tick: int):
    return make_scan(cast_ranges(aisle_segments(), x, 0.0, yaw), tick=tick)


def test_lookalike_places_with_different_scans_are_different_views(setup):
    bus, world, clock, handler, _ = setup
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    handler.handle(_odom(0))
    (obs0,) = handler.handle(_aisle_scan(0.2, 0.0, tick=0))
    assert (obs0.view_id, obs0.is_new_view) == (0, True)
    world.yaw = 1.0  # same scene (the repeated racks), 1 m further along the aisle
    handler.handle(_result(tick=20, yaw=1.0))
    handler.handle(_odom(20, yaw=1.0))
    handler.handle(_aisle_scan(1.2, 1.0, tick=20))
    (obs1,) = handler.handle(_odom(21, yaw=1.0))
    assert (obs1.view_id, obs1.is_new_view) == (1, True)
    world.yaw = -2.0
    handler.handle(_result(tick=40, yaw=-2.0))
    handler.handle(_odom(40, yaw=-2.0))
    handler.handle(_aisle_scan(0.25, -2.0, tick=40))
    (obs2,) = handler.handle(_odom(41, yaw=-2.0))
    assert (obs2.view_id, obs2.is_new_view, obs2.view_count) == (0, False, 2)
    assert handler.memory.has_profile(0) and handler.memory.has_profile(1)


def test_a_stale_scan_gives_no_range_profile(setup):
    bus, world, clock, handler, config = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    world.place = 2
    handler.handle(_result(tick=50))
    clock.t += config.scan_wait_s + 0.1
    (obs,) = handler.on_idle(clock.t)
    assert (obs.view_id, obs.is_new_view) == (1, True)
    assert handler.memory.has_profile(0) and not handler.memory.has_profile(1)


def test_restart_from_a_format_1_file_keeps_the_views(setup, caplog):
    bus, world, clock, handler, config = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    shutil.rmtree(f"{config.state_dir}/views")  # a state folder from before the segments
    np.savez(f"{config.state_dir}/views.npz", panoramas=np.asarray(handler.memory.panoramas()),
             format_version=np.int64(1))
    with caplog.at_level("WARNING"):
        restarted = PerceptionHandler(config, bus, clock=clock)
    assert len(restarted.memory) == 1 and not restarted.memory.has_profile(0)
    assert "no range profile" in caplog.text
    restarted.handle(_odom(1))
    restarted.handle(_odom(2))
    assert list(restarted.handle(_result(tick=1))) == []
    # Another scan: view 0 has no profile to contradict it, so appearance decides.
    (obs,) = restarted.handle(make_scan(np.full(360, 1.0), tick=1))
    assert (obs.view_id, obs.is_new_view) == (0, False)


def test_blackout_and_missing_cameras_give_view_minus_one(setup):
    bus, world, clock, handler, _ = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    world.blackout = True
    (obs,) = handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    assert (obs.view_id, obs.match_score, obs.is_new_view, obs.view_count) == (-1, 0.0, False, 0)
    del bus.replies[CameraRequest]
    handler.handle(_odom(1))
    (obs,) = handler.handle(_result(tick=0))
    assert (obs.step, obs.view_id, obs.is_new_view) == (1, -1, False)


def test_missing_scan_times_out_gracefully(setup):
    bus, world, clock, handler, config = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    assert list(handler.handle(_result(tick=50))) == []
    assert list(handler.on_idle(clock.t)) == []
    clock.t += config.scan_wait_s + 0.1
    (obs,) = handler.on_idle(clock.t)
    assert obs.step == 1 and obs.move is not None and obs.odom == obs.move.final_odom


def test_restart_remembers_views_and_steps(setup, rig):
    bus, world, clock, handler, config = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    world.place = 2
    handler.handle(_odom(1))
    handler.handle(_result(tick=0))
    restarted = PerceptionHandler(config, bus, clock=clock)
    assert len(restarted.memory) == 2
    restarted.handle(_odom(0))
    restarted.handle(make_scan(np.full(360, 3.0), tick=0))
    restarted.handle(_odom(1))
    world.place = 1
    # the result observed last, handed again to a restarted perception: observed again under its step
    # (the belief may never have had it), then never again
    (again,) = restarted.handle(_result(tick=0))
    assert again.step == 1
    assert restarted.handle(_result(tick=0)) == []
    (obs,) = restarted.handle(_result(tick=0, goal_id=7))
    assert (obs.step, obs.view_id, obs.is_new_view) == (2, 0, False)


def test_view_query_accepts_panoramas_and_camera_images(setup, rig):
    bus, world, clock, handler, _ = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    world.place = 2
    handler.handle(_odom(1))
    handler.handle(_result(tick=0))
    pano = handler.memory.panorama(1)
    big = np.repeat(np.repeat(pano, 2, axis=0), 2, axis=1)
    reply = handler.serve(ViewQuery(image=array_to_image(np.roll(big, 100, axis=1))))
    assert isinstance(reply, ViewMatch) and (reply.view_id, reply.view_count) == (1, 2)
    camera_image = rig.render(textured_scene(2), 2.5)[1]
    assert handler.serve(ViewQuery(image=array_to_image(camera_image))).view_id == 1
    noise = np.random.default_rng(0).integers(0, 255, (48, 256), dtype=np.uint8)
    assert handler.serve(ViewQuery(image=array_to_image(noise))).view_id == -1
    assert handler.serve(ViewQuery(image=array_to_image(np.zeros((2, 2), np.uint8)))).view_id == -1


def _belief(step: int, place: int, *, yaw: float = 0.0, localised: bool = True):
    from schemas.belief import BeliefState

    return BeliefState(seq=step, step=step, map_seq=step, current_place_id=place, confidence=1.0, entropy_nats=0.0,
                       believed=Pose2D(x_m=float(place), y_m=0.0, yaw_rad=yaw), localised=localised,
                       place_count=3, view_count=2)


def test_every_look_is_logged_with_its_place_and_a_picture_finds_it(setup, rig):
    bus, world, clock, handler, config = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    handler.handle(_belief(0, 10))
    world.place = 2
    handler.handle(_odom(1))  # the robot rests at the tick after its move's last: then it looks
    handler.handle(_result(tick=0))
    handler.handle(_belief(1, 11, localised=False))  # not localised: the look keeps no place
    assert handler.looks.place_ids == [10, -1] and handler.looks.xy[0] == (10.0, 0.0)
    camera_image = np.repeat(rig.render(textured_scene(2), 2.5)[1][:, :, None], 3, axis=2)
    reply = handler.serve(ViewQuery(image=array_to_image(camera_image)))
    assert reply.picture == "front" and reply.look_count == 2
    assert reply.candidates[0].step == 1 and reply.here is not None and reply.here.step == 1
    assert reply.here.score == pytest.approx(reply.candidates[0].score)
    # the rig's images side by side (left camera first) are split back into the cameras
    strip = np.hstack([np.repeat(im[:, :, None], 3, axis=2) for im in
                       (rig.render(textured_scene(1), 0.3)[i] for i in (1, 0, 2))])
    panorama = handler.serve(ViewQuery(image=array_to_image(strip)))
    assert panorama.picture == "panorama" and panorama.candidates[0].step == 0
    restarted = PerceptionHandler(config, bus, clock=clock)
    assert len(restarted.looks) == 2 and restarted.looks.place_ids == [10, -1]


def test_a_query_files_its_askers_place_first_so_the_answer_does_not_race_the_belief_state(setup, rig):
    """The planner asks right after a BeliefState; whether perception heard that state first must not matter."""
    replies = []
    for state_first in (True, False):
        bus, world, clock, handler, _ = setup
        handler = PerceptionHandler(PerceptionConfig(), bus, clock=clock)
        world.place = 1
        handler.handle(_odom(0))
        handler.handle(make_scan(np.full(360, 3.0), tick=0))
        handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
        handler.handle(_belief(0, 10))
        world.place = 2
        handler.handle(_odom(1))
        handler.handle(_result(tick=0))
        state = _belief(1, 11)
        if state_first:
            handler.handle(state)
        camera_image = np.repeat(rig.render(textured_scene(2), 2.5)[1][:, :, None], 3, axis=2)
        query = ViewQuery(image=array_to_image(camera_image), at_step=1, at_place_id=11,
                          at_x_m=state.believed.x_m, at_y_m=state.believed.y_m)
        replies.append(handler.serve(query))
        handler.handle(state)  # arriving late, it changes nothing
        assert handler.looks.place_ids == [10, 11] and handler.looks.xy[1] == (11.0, 0.0)
    assert replies[0] == replies[1]
    assert replies[0].here is not None and replies[0].here.place_id == 11
    assert any(c.place_id == 11 for c in replies[0].candidates)


def test_panoramas_follow_the_believed_heading(setup):
    bus, world, clock, handler, _ = setup
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    handler.handle(_belief(0, 0, yaw=1.2))  # the belief turned its frame (a kidnapping found)
    assert handler.progress.yaw_offset_rad == pytest.approx(1.2)
    world.yaw = 0.0
    handler.handle(_odom(10))
    handler.handle(_result(tick=10))
    handler.handle(make_scan(np.full(360, 3.0), tick=10))
    (obs,) = handler.handle(_odom(11))  # at rest at the next tick: the robot looks
    assert obs.view_id == 1 and obs.is_new_view, "the same scene, 1.2 rad off in the believed frame"


def test_runs_in_the_service_loop(rig):
    bus = FakeBus()
    world = World(rig)
    bus.replies[CameraRequest] = world.frames
    spec, handler = build(PerceptionConfig(), bus)
    assert spec is SPEC and spec.latest_only == ()  # every tick's scan is kept (an observation takes its own)
    stop, ready = threading.Event(), threading.Event()
    thread = threading.Thread(target=run_service, args=(bus, spec, handler),
                              kwargs={"stop": stop, "ready": ready.set, "health_period_s": 0.2}, daemon=True)
    thread.start()
    assert ready.wait(5)
    try:
        bus.inject(_odom(0))
        bus.inject(make_scan(np.full(360, 3.0), tick=0))
        bus.inject(Mission(mission_id=3, kind=MissionKind.EXPLORE))
        for _ in range(200):
            if bus.of_type(Observation):
                break
            stop.wait(0.02)
        (obs,) = bus.of_type(Observation)
        assert obs.step == 0 and obs.view_id == 0
        reply = bus.ask(ViewQuery(image=array_to_image(handler.memory.panorama(0))))
        for _ in range(200):
            if reply.message is not None:
                break
            stop.wait(0.02)
        assert isinstance(reply.message, ViewMatch) and reply.message.view_id == 0
    finally:
        stop.set()
        thread.join(5)
