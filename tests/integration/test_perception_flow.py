"""Perception over a real zenoh router: Mission / MoveResult in, Observation out, ViewQuery served.

A fake simulator (the in-process simulator core behind a camera queryable and a scan/odometry
publisher) runs on its own client session; perception runs ``run_service`` in a thread.
"""

from __future__ import annotations

import queue
import threading

import pytest

from schemas.base import Pose2D
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation, ViewMatch, ViewQuery
from schemas.simulator import CameraFrames, CameraRequest
from services.perception.adapter import build
from services.perception.config import PerceptionConfig
from services.perception.panorama import array_to_image
from tests.conftest import service_thread

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]


def _result(tick: int, pose: Pose2D) -> MoveResult:
    return MoveResult(goal_id=tick, status=MoveStatus.REACHED, action=0, target_place_id=-1, start_odom=pose,
                      final_odom=pose, believed_dx_m=0.0, believed_dy_m=0.0, believed_dyaw_rad=0.0, distance_m=0.0,
                      duration_s=0.0, tick=tick)


def test_observations_flow_over_zenoh(bus_factory, tmp_path):
    from services.simulator.core import Simulator

    sim = Simulator.from_world("warehouse_mini", seed=0)
    lock = threading.Lock()
    observations: queue.Queue[Observation] = queue.Queue()
    with bus_factory() as sim_bus, bus_factory() as perception_bus, bus_factory() as test_bus:
        def answer(_request, responder) -> None:
            with lock:
                frames: CameraFrames = sim.camera_frames()
            responder.reply(frames)

        camera = sim_bus.serve(CameraRequest, answer, lambda *_: None)
        sub = test_bus.subscribe(Observation, observations.put, lambda *_: None)
        spec, handler = build(PerceptionConfig(state_dir=str(tmp_path)), perception_bus)
        try:
            with service_thread(perception_bus, spec, handler):
                test_bus.publish(Mission(mission_id=1, kind=MissionKind.EXPLORE))
                # The observation waits for a scan; publish the current tick until it comes.
                obs0 = None
                for _ in range(50):
                    for msg in sim.tick_messages()[:2]:
                        sim_bus.publish(msg)
                    try:
                        obs0 = observations.get(timeout=0.2)
                        break
                    except queue.Empty:
                        continue
                assert obs0 is not None and obs0.step == 0 and obs0.view_id == 0 and obs0.is_new_view
                assert len(obs0.sector_free_m) == 12

                with lock:
                    for _ in range(10):
                        sim.step(0.0, 1.0)
                odom = sim.odometry_message()
                pose = Pose2D(x_m=odom.odom_x_m, y_m=odom.odom_y_m, yaw_rad=odom.odom_yaw_rad)
                moved_tick = sim.tick
                test_bus.publish(_result(moved_tick, pose))
                for msg in sim.tick_messages()[:2]:
                    sim_bus.publish(msg)
                with lock:
                    sim.step(0.0, 0.0)  # at rest at the next tick: perception looks then
                obs1 = None
                for _ in range(50):
                    for msg in sim.tick_messages()[:2]:
                        sim_bus.publish(msg)
                    try:
                        obs1 = observations.get(timeout=0.2)
                        if obs1.step == 0:  # the first one again (republished after 2 s): not an answer
                            obs1 = None
                            continue
                        break
                    except queue.Empty:
                        continue
                assert obs1 is not None and obs1.step == 1 and obs1.move is not None
                assert obs1.tick == moved_tick, "the scan and odometry of the move's own last tick"
                # Turned on the spot: the same place, seen with another heading.
                assert obs1.view_id == 0 and not obs1.is_new_view and obs1.match_score > 0.7

                pano = handler.memory.panorama(0)
                reply = test_bus.query(ViewQuery(image=array_to_image(pano)), ViewMatch, timeout_s=5.0)
                assert reply is not None and reply.view_id == 0 and reply.view_count == 1
        finally:
            sub.undeclare()
            camera.undeclare()
