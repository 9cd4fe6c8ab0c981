"""Finite but absurd input to the belief: refused at the boundary, and bounded work in the core.

Before (issue 17, finding 1): an ``Observation`` whose odometry jumped 10 km (or a ``MoveResult``
displacement of -9.2e18 m) made the candidate search grow with the displacement squared, and
``core.step`` never returned.
"""

from __future__ import annotations

import numpy as np
import pytest

from schemas.base import Pose2D
from schemas.codec import DecodeError, decode_body, encode
from schemas.errors import InputRejected
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from services.belief import core, inference
from services.belief.adapter import BeliefHandler
from services.belief.config import BeliefConfig, BeliefServiceConfig
from tests.unit.belief.synth import World, drive_to_place, target_of


def explored(steps: int = 4) -> tuple[BeliefHandler, World]:
    handler = BeliefHandler(BeliefServiceConfig())
    world = World()
    handler.handle(world.observe())
    for k in range(steps):
        target = target_of(handler.belief, k % 4 * 3)
        handler.handle(drive_to_place(world, handler.belief, target if target >= 0 else target_of(handler.belief, 0)))
    return handler, world


def jumped(obs: Observation, dx_m: float) -> Observation:
    return obs.model_copy(update={"odom": Pose2D(x_m=obs.odom.x_m + dx_m, y_m=obs.odom.y_m)})


@pytest.mark.timeout(20)
def test_an_odometry_jump_of_10_km_is_refused_and_changes_nothing():
    handler, world = explored()
    before, seq = handler.belief, handler.map_seq
    obs = jumped(world.observe(), 10_000.0)
    with pytest.raises(InputRejected, match="odometry moved") as info:
        handler.handle(obs)
    assert info.value.kind == "odometry_jump"
    assert handler.belief is before and handler.map_seq == seq


@pytest.mark.timeout(20)
def test_a_jump_seen_three_times_is_accepted_with_the_dead_reckoning_re_anchored():
    """A robot carried far away with its odometry (or an odometry reset) must not stall the loop for ever."""
    handler, world = explored()
    obs = jumped(world.observe(), 10_000.0)
    for _ in range(2):
        with pytest.raises(InputRejected):
            handler.handle(obs)
    out = handler.handle(obs)
    assert len(out) == 2 and handler.belief.last_step == obs.step
    assert abs(handler.belief.believed_x_m) < 100.0, "no 10 km displacement was integrated"


def test_a_move_displacement_of_minus_9e18_m_never_decodes():
    handler, world = explored()
    obs = world.observe(move=MoveResult(goal_id=9, status=MoveStatus.REACHED, action=0, target_place_id=-1,
                                        start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=0, y_m=0),
                                        believed_dx_m=0.6, believed_dy_m=0.0, believed_dyaw_rad=0.0, distance_m=0.6,
                                        duration_s=3.0, tick=3))
    body, _ = encode(obs)
    import msgpack
    data = msgpack.unpackb(body)
    data["move"]["believed_dx_m"] = -9.2e18
    with pytest.raises(DecodeError, match="invalid field"):
        decode_body(msgpack.packb(data), Observation)


@pytest.mark.timeout(20)
def test_a_move_reporting_more_than_the_robot_can_drive_is_refused():
    handler, world = explored()
    before = handler.belief
    move = MoveResult(goal_id=9, status=MoveStatus.REACHED, action=0, target_place_id=-1,
                      start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=0, y_m=0), believed_dx_m=-50_000.0,
                      believed_dy_m=0.0, believed_dyaw_rad=0.0, distance_m=0.6, duration_s=3.0, tick=3)
    with pytest.raises(InputRejected, match="reports 5e"):
        handler.handle(world.observe(move=move))
    assert handler.belief is before


def test_a_step_far_beyond_the_last_one_is_refused():
    handler, world = explored()
    obs = world.observe().model_copy(update={"step": 2**39})
    with pytest.raises(InputRejected, match="beyond the last one") as info:
        handler.handle(obs)
    assert info.value.kind == "step_window"


@pytest.mark.timeout(30)
def test_the_core_bounds_its_search_whatever_the_displacement(monkeypatch):
    """The core itself (no adapter): a 10 km displacement is searched within max_search_radius_m."""
    handler, world = explored()
    cfg = BeliefConfig()
    radii = []
    real_infer = inference.infer

    def spy(editor, *args, **kwargs):
        real_near = editor.near

        def near(x, y, radius):
            radii.append(radius)
            return real_near(x, y, radius)
        editor.near = near
        return real_infer(editor, *args, **kwargs)

    monkeypatch.setattr(core, "infer", spy)
    belief, _report = core.step(handler.belief, jumped(world.observe(), 10_000.0), cfg)
    assert radii and max(radii) <= cfg.max_search_radius_m
    assert np.isclose(belief.q_probs.sum(), 1.0)


@pytest.mark.timeout(30)
def test_a_huge_radius_visits_the_occupied_cells_only():
    handler, _world = explored()
    places = handler.belief.places
    everything = places.near(0.0, 0.0, 1e9)  # 4e18 cells in the box: this used to never return
    assert sorted(everything) == list(range(places.place_count))
