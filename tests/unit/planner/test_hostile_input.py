"""Absurd but well-typed input to the planner, and how it resynchronises (issue 17, findings 1 and 3).

Before: a ``BeliefState`` with step 2**63 - 1 made the planner ignore every later state (a new
Mission did not reset it); a ``MapUpdate`` with a place at x = 1e308 and novelty 1e308 entered the
graph and every later decision failed on NaN, the planner reloading a snapshot only on a gap; and
after a stall, an extra look taken while the robot moved doubled the moves in flight for the rest
of the run.
"""

from __future__ import annotations

import math

import msgpack
import pytest

from schemas.base import Pose2D
from schemas.belief import BeliefState, MapSnapshot, MapSnapshotRequest, MapUpdate, PlaceInfo
from schemas.codec import DecodeError, decode_body, encode
from schemas.errors import InputRejected
from schemas.limits import MAX_EXTENT_M, MAX_NOVELTY_M2
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.planner import Decision, MoveTo
from services.planner import adapter as planner_adapter
from tests.unit.planner.maps import belief_at, lattice_map
from tests.unit.planner.test_adapter import CELLS, _feed, _handler

HERE = list(CELLS).index((0, 0))


def result(goal_id: int) -> MoveResult:
    return MoveResult(goal_id=goal_id, status=MoveStatus.REACHED, action=0, target_place_id=-1,
                      start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=0, y_m=0), believed_dx_m=0.65,
                      believed_dy_m=0, believed_dyaw_rad=0, distance_m=0.65, duration_s=3, tick=30)


def answering(state: BeliefState, goal_id: int, mission_id: int = 1) -> BeliefState:
    return state.model_copy(update={"move_goal_id": goal_id, "mission_id": mission_id})


def started():
    h, bus = _handler()
    u = lattice_map(CELLS, diagonal=False)
    first = _feed(h, u, Mission(mission_id=1, kind=MissionKind.EXPLORE), belief_at(u, HERE, step=3))
    return h, bus, u, first[1]


def test_a_step_of_2_63_never_decodes():
    _h, _bus, u, _move = started()
    data = msgpack.unpackb(encode(belief_at(u, HERE, step=4))[0])
    data["step"] = 2**63 - 1
    with pytest.raises(DecodeError):
        decode_body(msgpack.packb(data), BeliefState)


def test_a_step_far_beyond_the_window_is_refused_and_the_next_one_decided():
    h, _bus, u, move = started()
    with pytest.raises(InputRejected, match="beyond the last one") as info:
        h.handle(answering(belief_at(u, HERE, step=2**39), move.goal_id))
    assert info.value.kind == "step_window" and h.last_step == 3
    out = _feed(h, answering(belief_at(u, HERE, step=4), move.goal_id))
    assert isinstance(out[0], Decision) and out[0].step == 4


def test_a_new_mission_resets_the_step_window():
    """The absurd step came first (nothing to compare it with): a new mission re-reads the belief's step."""
    h, _bus = _handler()
    u = lattice_map(CELLS, diagonal=False)
    _feed(h, u, Mission(mission_id=1, kind=MissionKind.EXPLORE))
    poisoned = _feed(h, belief_at(u, HERE, step=2**39))
    assert h.last_step == 2**39 and isinstance(poisoned[0], Decision)
    assert _feed(h, belief_at(u, HERE, step=5)) == []  # stale next to the poisoned step
    _feed(h, Mission(mission_id=2, kind=MissionKind.EXPLORE), result(poisoned[1].goal_id))
    out = _feed(h, answering(belief_at(u, HERE, step=6), -1, mission_id=2))  # the new mission's look
    assert isinstance(out[0], Decision) and out[0].step == 6


@pytest.mark.parametrize("field,value", [("x_m", 1e308), ("y_m", -1e308), ("novelty_m2", 1e308),
                                         ("x_m", MAX_EXTENT_M * 1.01), ("novelty_m2", MAX_NOVELTY_M2 * 1.01)])
def test_a_place_out_of_the_physical_bounds_never_decodes(field, value):
    _h, _bus, u, _move = started()
    update = MapUpdate(seq=1, places=[PlaceInfo(place_id=99, x_m=1.0, y_m=1.0, visited=False, view_id=-1,
                                                novelty_m2=1.0)], action_count=13)
    data = msgpack.unpackb(encode(update)[0])
    data["places"][0][field] = value
    with pytest.raises(DecodeError):
        decode_body(msgpack.packb(data), MapUpdate)


def test_a_failed_decision_reloads_the_map_from_the_belief(monkeypatch):
    h, bus, u, move = started()
    asked = []

    def snapshot(request):
        asked.append(request)
        return MapSnapshot(seq=u.seq, places=u.places, edges=u.edges, action_count=13, influence_radius_m=0.5,
                           step_m=0.65)

    bus.replies[MapSnapshotRequest] = snapshot
    real = planner_adapter.decide
    monkeypatch.setattr(planner_adapter, "decide", lambda ctx, cfg: (_ for _ in ()).throw(ValueError("nan")))
    with pytest.raises(ValueError):
        h.handle(answering(belief_at(u, HERE, step=4), move.goal_id))
    monkeypatch.setattr(planner_adapter, "decide", real)
    out = _feed(h, answering(belief_at(u, HERE, step=5), move.goal_id))
    assert len(asked) == 1 and isinstance(out[0], Decision)


def test_a_map_that_disagrees_with_the_belief_is_reloaded():
    """A forged delta with the right seq would otherwise stay in the mirror for good."""
    h, bus, u, move = started()
    asked = []
    bus.replies[MapSnapshotRequest] = lambda req: asked.append(req) or MapSnapshot(
        seq=u.seq, places=u.places, edges=u.edges, action_count=13, influence_radius_m=0.5, step_m=0.65)
    state = answering(belief_at(u, HERE, step=4), move.goal_id).model_copy(
        update={"place_count": len(u.places) + 3})
    _feed(h, state)
    assert len(asked) == 1


def _counting_snapshots(bus, u):
    asked = []
    bus.replies[MapSnapshotRequest] = lambda req: asked.append(req) or MapSnapshot(
        seq=u.seq + 1, places=u.places, edges=u.edges, action_count=13, influence_radius_m=0.5, step_m=0.65)
    return asked


def test_a_state_that_comes_before_its_map_delta_waits_for_it():
    """The MapUpdate and the BeliefState come through two subscriptions (a delivery thread each). Before, a
    state that came first loaded a snapshot (exact novelty, where the deltas' is stale by up to
    novelty_publish_delta_m2), so the mirror and the decisions depended on the machine's load: 1 run in 3 of
    ``cogmap bench determinism`` on warehouse_small parted at decision 20 (issue 17, finding 7)."""
    h, bus, u, move = started()
    asked = _counting_snapshots(bus, u)
    state = answering(belief_at(u, HERE, step=4, map_seq=u.seq + 1), move.goal_id)
    assert _feed(h, state) == []
    out = _feed(h, MapUpdate(seq=u.seq + 1, places=[], action_count=13))
    assert isinstance(out[0], Decision) and out[0].step == 4
    assert asked == [], "the deltas made the mirror: no snapshot"
    assert _feed(h, state) == [], "decided once"


def test_a_state_whose_map_delta_never_comes_loads_the_snapshot():
    h, bus, u, move = started()
    asked = _counting_snapshots(bus, u)
    state = answering(belief_at(u, HERE, step=4, map_seq=u.seq + 1), move.goal_id)
    assert _feed(h, state) == []
    out = _feed(h, state)  # the belief re-publishes its state after 2 s of quiet
    assert isinstance(out[0], Decision) and len(asked) == 1


def test_an_extra_look_while_a_move_is_in_flight_is_skipped():
    """After a 10 s stall the harness's re-sent mission made perception look again: two moves per step."""
    h, _bus, u, move = started()
    look = answering(belief_at(u, HERE, step=4), -1)  # a look taken while the robot drives `move`
    assert _feed(h, look) == []
    after_move = answering(belief_at(u, HERE, step=5), move.goal_id)
    out = _feed(h, result(move.goal_id), after_move)
    assert isinstance(out[0], Decision) and isinstance(out[1], MoveTo)
    assert _feed(h, answering(belief_at(u, HERE, step=6), move.goal_id)) == [], "the old move again: skipped"


def test_a_state_of_another_mission_is_skipped():
    h, _bus, u, move = started()
    assert _feed(h, answering(belief_at(u, HERE, step=4), move.goal_id, mission_id=7)) == []


def test_a_lost_move_result_does_not_stall_the_planner():
    h, _bus, u, move = started()
    outs = [_feed(h, answering(belief_at(u, HERE, step=4 + k), -1)) for k in range(5)]
    assert outs[:4] == [[], [], [], []] and isinstance(outs[4][0], Decision)


def test_decisions_on_in_bounds_extremes_stay_finite():
    """A place at the edge of the physical bounds (and the largest novelty) must not produce NaN."""
    h, _bus, u, move = started()
    far = PlaceInfo(place_id=len(u.places), x_m=MAX_EXTENT_M, y_m=-MAX_EXTENT_M, visited=False, view_id=-1,
                    novelty_m2=MAX_NOVELTY_M2)
    _feed(h, MapUpdate(seq=u.seq + 1, places=[far], action_count=13))
    out = _feed(h, answering(belief_at(u, HERE, step=4, map_seq=u.seq + 1), move.goal_id).model_copy(
        update={"place_count": len(u.places) + 1}))
    decision = out[0]
    assert isinstance(decision, Decision)
    assert all(math.isfinite(c.value) for c in decision.candidates)


def test_a_restarted_planner_never_reuses_a_goal_id(tmp_path):
    """Before: a planner restarted on the same belief state sent the goal id its predecessor had used; motion
    skipped it as a repeat (it had cancelled it when the planner's liveliness vanished) and the loop stalled."""
    from services.planner.adapter import PlannerHandler
    from tests.fakes import FakeBus
    from tests.unit.planner.test_adapter import CFG

    config = CFG.model_copy(update={"state_dir": str(tmp_path)})
    u = lattice_map(CELLS, diagonal=False)
    first = PlannerHandler(config, FakeBus())
    out = _feed(first, u, Mission(mission_id=1, kind=MissionKind.EXPLORE), belief_at(u, HERE, step=3))
    restarted = PlannerHandler(config, FakeBus())
    again = _feed(restarted, u, Mission(mission_id=1, kind=MissionKind.EXPLORE), belief_at(u, HERE, step=3))
    assert again[1].goal_id > out[1].goal_id
