"""Perception after a simulator restart and its own restart (issue 17, finding 3: resynchronisation)."""

from __future__ import annotations

import numpy as np

from schemas.mission import Mission, MissionKind
from schemas.simulator import CameraRequest
from services.perception.adapter import PerceptionHandler
from services.perception.config import PerceptionConfig
from tests.fakes import FakeBus
from tests.unit.perception.conftest import make_scan
from tests.unit.perception.test_adapter import Clock, World, _odom, _result


def test_a_result_from_before_a_simulator_restart_is_observed_at_once(rig, tmp_path):
    """Motion cancels its goal at the old tick when the simulator's tick goes back: that tick never comes."""
    bus, world, clock = FakeBus(), World(rig), Clock()
    bus.replies[CameraRequest] = world.frames
    handler = PerceptionHandler(PerceptionConfig(state_dir=str(tmp_path)), bus, clock=clock)
    handler.handle(_odom(0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    (look,) = handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    for tick in range(1, 121):
        handler.handle(_odom(tick))
        handler.handle(make_scan(np.full(360, 3.0), tick=tick))
    handler.handle(_odom(115))  # the simulator restarted from its checkpoint of tick 115
    handler.handle(make_scan(np.full(360, 2.0), tick=115))
    (obs,) = handler.handle(_result(tick=120))  # no 10 s wait for a tick 120 that will not come again
    assert obs.step == look.step + 1 and obs.tick == 115 and max(obs.sector_free_m) < 2.01
