"""Fuzzing the boundary (issue 17): the codec never raises anything but a ``CodecError``, and a message
that is well typed but absurd leaves every adapter in bounded time with its state unchanged.

Bounded time is the test's timeout (pytest-timeout): before the fixes an odometry jump of 10 km made
the belief's step never return, so these examples hung. No wall-clock assertion is made.
"""

from __future__ import annotations

import math

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from schemas import REGISTRY
from schemas.base import Point2D, Pose2D
from schemas.belief import MapUpdate, PlaceInfo
from schemas.codec import CodecError, decode, encode, encoding_for
from schemas.errors import CogmapError, InputRejected
from schemas.limits import MAX_COUNT, MAX_EXTENT_M, MAX_NOVELTY_M2
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus, Twist
from schemas.planner import Decision, MoveTo
from schemas.simulator import Odometry, SimCommand
from tests.contract.examples import EXAMPLES

SCHEMAS = sorted(REGISTRY.values(), key=lambda c: c.SCHEMA)
FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.function_scoped_fixture])

# --- the codec -------------------------------------------------------------------------------------

json_like = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(2**63), max_value=2**64 - 1) | st.floats(allow_nan=True)
    | st.text(max_size=20) | st.binary(max_size=40),
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=12), inner, max_size=6),
    max_leaves=30)


def _decodes_or_codec_error(payload: bytes, cls) -> None:
    try:
        msg = decode(payload, encoding_for(cls), cls)
    except CodecError:
        return
    assert isinstance(msg, cls)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("cls", SCHEMAS, ids=lambda c: c.SCHEMA)
@FUZZ
@given(data=st.data())
def test_the_codec_raises_only_codec_errors(cls, data):
    golden, _ = encode(EXAMPLES[cls])
    fields = msgpack.unpackb(golden)
    choice = data.draw(st.sampled_from(["bytes", "structure", "field", "truncate", "flip"]))
    if choice == "bytes":
        payload = data.draw(st.binary(max_size=2048))
    elif choice == "structure":
        payload = msgpack.packb(data.draw(json_like), use_bin_type=True)
    elif choice == "field":
        key = data.draw(st.sampled_from(sorted(fields)))
        payload = msgpack.packb({**fields, key: data.draw(json_like)}, use_bin_type=True)
    elif choice == "truncate":
        payload = golden[: data.draw(st.integers(0, max(0, len(golden) - 1)))]
    else:
        i = data.draw(st.integers(0, len(golden) - 1))
        payload = golden[:i] + bytes([golden[i] ^ data.draw(st.integers(1, 255))]) + golden[i + 1:]
    _decodes_or_codec_error(payload, cls)


# --- absurd but well-typed messages to each adapter -----------------------------------------------

extreme = st.sampled_from([0.0, -MAX_EXTENT_M, MAX_EXTENT_M, 1e4, -1e4, 1e-300]) | st.floats(
    min_value=-MAX_EXTENT_M, max_value=MAX_EXTENT_M, allow_nan=False)
big_count = st.sampled_from([0, 1, 2**31, 2**39, MAX_COUNT]) | st.integers(0, MAX_COUNT)


def _result(goal_id: int, tick: int, dx: float, duration_s: float) -> MoveResult:
    return MoveResult(goal_id=goal_id, status=MoveStatus.REACHED, action=0, target_place_id=-1,
                      start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=dx, y_m=0), believed_dx_m=dx,
                      believed_dy_m=0.0, believed_dyaw_rad=0.0, distance_m=abs(dx), duration_s=duration_s, tick=tick)


@pytest.fixture(scope="module")
def explored_belief():
    from services.belief.adapter import BeliefHandler
    from services.belief.config import BeliefServiceConfig
    from tests.unit.belief.synth import World, drive_to_place, target_of

    handler = BeliefHandler(BeliefServiceConfig())
    world = World()
    handler.handle(world.observe())
    for k in range(3):
        target = target_of(handler.belief, k * 3)
        handler.handle(drive_to_place(world, handler.belief, target if target >= 0 else target_of(handler.belief, 0)))
    return handler, world


@pytest.mark.timeout(300)
@FUZZ
@given(dx=extreme, dy=extreme, step_jump=big_count, tick_jump=st.integers(0, 10**6), move_dx=extreme,
       duration=st.floats(0, 1e6))
def test_the_belief_refuses_or_bounds_an_absurd_observation(explored_belief, dx, dy, step_jump, tick_jump, move_dx,
                                                            duration):
    import copy

    handler, world = explored_belief
    handler = copy.copy(handler)  # the same model, fresh counters (the model itself is immutable)
    before = (handler.belief, handler.map_seq, handler.state_seq)
    obs = world.observe()
    obs = obs.model_copy(update={
        "step": min(MAX_COUNT, handler.belief.last_step + 1 + step_jump),
        "tick": min(MAX_COUNT, obs.tick + tick_jump),
        "odom": Pose2D(x_m=dx, y_m=dy), "move": _result(1, obs.tick, move_dx, duration)})
    world.step -= 1
    try:
        out = list(handler.handle(obs))
    except InputRejected:
        assert (handler.belief, handler.map_seq, handler.state_seq) == before
        return
    assert len(out) >= 2
    assert all(math.isfinite(v) for v in (handler.belief.believed_x_m, handler.belief.believed_y_m))


@pytest.fixture(scope="module")
def deciding_planner():
    from services.planner.config import MctsConfig, PlannerConfig
    from tests.fakes import FakeBus
    from tests.unit.planner.maps import belief_at, lattice_map

    cells = {(i, 0): (i <= 1, i + 2 if i <= 1 else -1) for i in range(-2, 4)}
    u = lattice_map(cells, diagonal=False)
    return PlannerConfig(mcts=MctsConfig(sample_action=False)), FakeBus, u, belief_at, list(cells).index((0, 0))


@pytest.mark.timeout(300)
@FUZZ
@given(step=big_count, map_seq=big_count, x=extreme, y=extreme, novelty=st.floats(0, MAX_NOVELTY_M2),
       place_id=st.integers(0, 10**6))
def test_the_planner_refuses_or_decides_finitely(deciding_planner, step, map_seq, x, y, novelty, place_id):
    from services.planner.adapter import PlannerHandler

    config, fake_bus, u, belief_at, here = deciding_planner
    h = PlannerHandler(config, fake_bus())
    h.handle(u)
    h.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    first = list(h.handle(belief_at(u, here, step=3)))
    h.handle(MapUpdate(seq=u.seq + 1, places=[PlaceInfo(place_id=min(place_id, len(u.places)), x_m=x, y_m=y,
                                                        visited=False, view_id=-1, novelty_m2=novelty)],
                       action_count=13))
    state = belief_at(u, here, step=3).model_copy(update={"step": step, "map_seq": map_seq,
                                                         "move_goal_id": first[1].goal_id})
    before = (h.last_step, h.next_goal_id)
    try:
        out = list(h.handle(state))
    except InputRejected:
        assert (h.last_step, h.next_goal_id) == before
        return
    except CogmapError:
        return  # a typed refusal (e.g. the map cannot hold the place): the service goes on
    for msg in out:
        if isinstance(msg, Decision):
            assert all(math.isfinite(c.value) for c in msg.candidates)
        if isinstance(msg, MoveTo):
            assert all(abs(p.x_m) <= MAX_EXTENT_M and abs(p.y_m) <= MAX_EXTENT_M for p in msg.waypoints)


@pytest.mark.timeout(300)
@FUZZ
@given(x=extreme, y=extreme, tick=big_count, timeout=st.floats(0.01, 3600))
def test_motion_drives_an_absurd_goal_in_bounded_time(x, y, tick, timeout):
    import struct

    from schemas.simulator import LaserScan
    from services.motion.adapter import MotionHandler
    from services.motion.config import MotionConfig

    handler = MotionHandler(MotionConfig())
    tick = min(tick, MAX_COUNT - 1)
    odom = Odometry(tick=tick, odom_x_m=0.0, odom_y_m=0.0, odom_yaw_rad=0.0, v_mps=0.0, w_radps=0.0)
    scan = LaserScan(tick=tick, angle_min_rad=0.0, angle_increment_rad=2 * math.pi / 360, range_min_m=0.1,
                     range_max_m=12.0, beam_count=360, ranges_m=struct.pack("<360f", *([3.0] * 360)))
    handler.handle(odom)
    out = list(handler.handle(MoveTo(goal_id=1, waypoints=[Point2D(x_m=x, y_m=y)], believed_start=Pose2D(x_m=0, y_m=0),
                                     timeout_s=timeout)))
    out += list(handler.handle(scan))
    assert all(isinstance(m, Twist | MoveResult) for m in out)
    assert sum(isinstance(m, Twist) for m in out) <= 1, "one command per tick"


@pytest.fixture(scope="module")
def simulator():
    from services.simulator.adapter import SimulatorAdapter
    from services.simulator.config import SimulatorConfig
    from services.simulator.core import Simulator

    config = SimulatorConfig(world="warehouse_mini")
    sim = Simulator.from_config(config)
    yield sim, SimulatorAdapter(sim, config)
    del sim


@pytest.mark.timeout(300)
@FUZZ
@given(x=extreme, y=extreme, yaw=st.floats(-1e4, 1e4), command_id=big_count, tick=big_count)
def test_the_simulator_refuses_an_absurd_teleport_and_a_twist_of_another_tick(simulator, x, y, yaw, command_id,
                                                                              tick):
    sim, adapter = simulator
    before = (sim.tick, sim.true_pose)
    if tick != sim.tick:
        assert list(adapter.handle(Twist(tick=tick, v_mps=0.1, w_radps=0.0))) == []
        assert (sim.tick, sim.true_pose) == before
    inside = sim.world.is_free(x, y) and sim.world.clearance_m(x, y) > 0.3
    out = list(adapter.handle(SimCommand(command_id=command_id, kind="teleport", true_x_m=x, true_y_m=y,
                                         true_yaw_rad=yaw)))
    if not inside and not out:
        assert (sim.tick, sim.true_pose) == before


@pytest.mark.timeout(300)
@FUZZ
@given(tick=big_count, goal_id=big_count, dx=extreme)
def test_perception_waits_boundedly_for_an_absurd_result(tick, goal_id, dx):
    from services.perception.adapter import PerceptionHandler
    from services.perception.config import PerceptionConfig
    from tests.fakes import FakeBus

    class Clock:
        t = 0.0

        def __call__(self) -> float:
            return self.t

    clock = Clock()
    handler = PerceptionHandler(PerceptionConfig(), FakeBus(), clock=clock)
    assert list(handler.handle(_result(goal_id, tick, dx, 1.0))) == []  # waits for its tick...
    assert len(handler.pending) == 1
    clock.t += 11.0
    (obs,) = handler.on_idle(clock.t)  # ... and no longer than its fault timer
    assert obs.move is not None and obs.move.goal_id == goal_id
