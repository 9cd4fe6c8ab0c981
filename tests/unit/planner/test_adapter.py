import struct

from runtime.service import run_service
from schemas.base import Image, Pose2D
from schemas.belief import MapSnapshot, MapSnapshotRequest, MapUpdate
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import LookCandidate, ViewMatch, ViewQuery
from schemas.planner import Decision, DecisionStage, MoveTo, PlannerMode
from schemas.simulator import LaserScan, Odometry
from services.planner.adapter import SPEC, PlannerHandler, build
from services.planner.config import MctsConfig, PlannerConfig
from tests.fakes import FakeBus
from tests.unit.planner.maps import belief_at, lattice_map

CELLS = {(i, 0): (i <= 1, i + 2 if i <= 1 else -1) for i in range(-2, 4)}
CFG = PlannerConfig(mcts=MctsConfig(sample_action=False))


def _handler(config=CFG):
    bus = FakeBus()
    return PlannerHandler(config, bus), bus


def _feed(handler, *msgs):
    out = []
    for m in msgs:
        out.extend(handler.handle(m))
    return out


def _answering(belief, out):
    """``belief`` as the belief's answer to the last move in ``out`` (the planner decides on no other)."""
    return belief.model_copy(update={"move_goal_id": out[-1].goal_id})


def test_only_the_frontier_baseline_takes_every_scan_and_odometry():
    agent, _ = build(PlannerConfig(), FakeBus())
    baseline, _ = build(PlannerConfig(strategy="frontier"), FakeBus())
    assert LaserScan not in agent.subscribes and Odometry not in agent.subscribes  # two deliveries a tick saved
    assert {LaserScan, Odometry} <= set(baseline.subscribes)
    assert set(agent.subscribes) == set(baseline.subscribes) - {LaserScan, Odometry}


def test_belief_state_gives_a_decision_and_a_move():
    h, _ = _handler()
    u = lattice_map(CELLS, diagonal=False)
    here = list(CELLS).index((0, 0))
    out = _feed(h, u, Mission(mission_id=1, kind=MissionKind.EXPLORE), belief_at(u, here, step=3))
    decision, move = out
    assert isinstance(decision, Decision) and isinstance(move, MoveTo)
    assert decision.mode is PlannerMode.EXPLORE and decision.step == 3
    assert decision.goal_id == move.goal_id and decision.latency_ms >= 0 and decision.candidates
    assert move.action == decision.action and move.target_place_id == list(CELLS).index((1, 0))
    assert move.believed_start.x_m == 0.0 and move.waypoints[0].x_m == 0.65
    # one decision per step; a new step gets a new goal id
    assert _feed(h, belief_at(u, here, step=3)) == []
    assert _feed(h, belief_at(u, here, step=4)) == [], "a look while the move is in flight is skipped"
    again = _feed(h, belief_at(u, here, step=5).model_copy(update={"move_goal_id": move.goal_id}))
    assert again[1].goal_id == 5 > move.goal_id  # a new goal id, the belief step its floor


def test_no_decision_without_a_mission_or_after_stop():
    h, _ = _handler()
    u = lattice_map(CELLS, diagonal=False)
    assert _feed(h, u, belief_at(u, 0, step=1)) == []
    _feed(h, Mission(mission_id=1, kind=MissionKind.EXPLORE), Mission(mission_id=2, kind=MissionKind.STOP))
    assert _feed(h, belief_at(u, 0, step=2)) == []


def test_missed_delta_asks_for_a_snapshot():
    h, bus = _handler()
    u = lattice_map(CELLS, diagonal=False, seq=0)
    later = lattice_map(CELLS, diagonal=False, seq=5)
    asked = []

    def answer(req):
        asked.append(req)
        return MapSnapshot(seq=5, places=later.places, edges=later.edges, action_count=later.action_count,
                           influence_radius_m=0.5, step_m=0.65)

    bus.replies[MapSnapshotRequest] = answer
    _feed(h, u, Mission(mission_id=1, kind=MissionKind.EXPLORE))
    _feed(h, MapUpdate(seq=3, action_count=13))  # 1 and 2 were missed
    out = _feed(h, belief_at(later, 0, step=2))
    assert len(asked) == 1 and h.graph.seq == 5
    assert isinstance(out[0], Decision)
    _feed(h, MapUpdate(seq=6, action_count=13))
    assert h.graph.seq == 6


def test_exploration_done_publishes_done_and_no_move():
    h, _ = _handler()
    u = lattice_map({(i, 0): (True, i) for i in range(3)}, diagonal=False)
    out = _feed(h, u, Mission(mission_id=1, kind=MissionKind.EXPLORE), belief_at(u, 0, step=1))
    assert len(out) == 1 and out[0].done and out[0].goal_id == -1
    assert _feed(h, belief_at(u, 0, step=2)) == []


def _match(candidates, here=None, looks=10):
    return ViewMatch(view_id=-1, match_score=0.5, view_count=3, look_count=looks, picture="front",
                     candidates=[LookCandidate(place_id=p, view_id=-1, step=0, score=0.8, gap=0.1, probability=q)
                                 for p, q in candidates],
                     here=None if here is None else LookCandidate(place_id=-1, view_id=-1, step=here[0], score=0.8,
                                                                   gap=0.1, probability=here[1]))


def test_a_goal_picture_not_seen_yet_is_found_by_exploring_then_verified_by_a_fresh_look():
    h, bus = _handler()
    cells = {(i, 0): (i < 7, i) for i in range(8)}  # place 7 unvisited: something left to explore
    u = lattice_map(cells, diagonal=False)
    replies = iter([_match([], here=(1, 0.01)),                          # nothing yet: explore
                    _match([(6, 0.97)], here=(2, 0.02)),                 # place 6 is likely: go there
                    _match([(6, 0.97)], here=(3, 0.97))])                # the fresh look at place 6 agrees
    asked = []
    bus.replies[ViewQuery] = lambda req: (asked.append(req), next(replies))[1]
    img = Image(width_px=1, height_px=1, encoding="mono8", data=b"\x00")
    _feed(h, u, Mission(mission_id=1, kind=MissionKind.REACH, goal_image=img))
    first = _feed(h, belief_at(u, 0, step=1))
    assert not first[0].done and first[0].mode is not PlannerMode.GOAL
    second = _feed(h, _answering(belief_at(u, 0, step=2), first))
    assert second[0].mode is PlannerMode.GOAL and second[1].waypoints[-1].x_m > 0.65
    third = _feed(h, _answering(belief_at(u, 6, step=3), second))
    assert len(third) == 1 and third[0].done and third[0].diagnostics.stage is DecisionStage.GOAL_REACHED
    assert len(asked) == 3, "perception is asked at every decision"


def test_a_candidate_the_fresh_look_disproves_is_dropped_and_the_next_one_tried():
    h, bus = _handler()
    cells = {(i, 0): (True, i) for i in range(8)}
    u = lattice_map(cells, diagonal=False)
    replies = iter([_match([(2, 0.9), (7, 0.85)], here=(1, 0.05)),
                    _match([(2, 0.9), (7, 0.85)], here=(2, 0.05))])  # at place 2 the picture does not match
    bus.replies[ViewQuery] = lambda req: next(replies)
    img = Image(width_px=1, height_px=1, encoding="mono8", data=b"\x00")
    _feed(h, u, Mission(mission_id=1, kind=MissionKind.REACH, goal_image=img))
    out = _feed(h, belief_at(u, 0, step=1))
    assert out[0].mode is PlannerMode.GOAL and not out[0].done
    out = _feed(h, _answering(belief_at(u, 2, step=2), out))
    assert not out[0].done and 2 in h.goal.picture.rejected
    assert out[0].mode is PlannerMode.GOAL and out[1].waypoints[-1].x_m > 2 * 0.65, "on to place 7"


def test_a_goal_picture_nothing_shows_is_not_found_once_everything_is_explored():
    h, bus = _handler()
    u = lattice_map({(i, 0): (True, i) for i in range(4)}, diagonal=False)
    bus.replies[ViewQuery] = lambda req: _match([(3, 0.01)], here=(1, 0.01))
    img = Image(width_px=1, height_px=1, encoding="mono8", data=b"\x00")
    _feed(h, u, Mission(mission_id=1, kind=MissionKind.REACH, goal_image=img))
    out = _feed(h, belief_at(u, 0, step=1))
    assert len(out) == 1 and out[0].done and out[0].diagnostics.stage is DecisionStage.EXPLORE_COMPLETE
    assert "goal not found" in out[0].reason


def test_frontier_strategy_from_scans_and_odometry():
    h, _ = _handler(PlannerConfig(strategy="frontier"))
    u = lattice_map(CELLS, diagonal=False)
    n = 360
    ranges = [3.0 if (k < 20 or k > 340) else 1.0 for k in range(n)]
    scan = LaserScan(tick=4, angle_min_rad=0.0, angle_increment_rad=6.283185307 / n, range_min_m=0.12,
                     range_max_m=12.0, beam_count=n, ranges_m=struct.pack(f"<{n}f", *ranges))
    odom = Odometry(tick=4, odom_x_m=0.0, odom_y_m=0.0, odom_yaw_rad=0.0, v_mps=0.0, w_radps=0.0)
    out = _feed(h, Mission(mission_id=1, kind=MissionKind.EXPLORE), u, odom, scan, belief_at(u, 2, step=1))
    decision, move = out
    assert decision.mode is PlannerMode.FRONTIER and move.action == -1
    assert move.believed_start == Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0)
    blacklisted = len(h.frontier.blacklist)
    fail = MoveResult(goal_id=move.goal_id, status=MoveStatus.TIMEOUT, action=-1, target_place_id=-1,
                      start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=0, y_m=0), believed_dx_m=0,
                      believed_dy_m=0, believed_dyaw_rad=0, distance_m=0, duration_s=60, tick=9)
    _feed(h, fail)
    assert len(h.frontier.blacklist) == blacklisted + 1


def test_run_service_with_fake_bus():
    import threading

    h, bus = _handler()
    stop = threading.Event()
    ready = threading.Event()
    t = threading.Thread(target=run_service, args=(bus, SPEC, h),
                         kwargs={"stop": stop, "ready": ready.set, "health_period_s": 0.2}, daemon=True)
    t.start()
    assert ready.wait(5)
    u = lattice_map(CELLS, diagonal=False)
    bus.inject(u)
    bus.inject(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    bus.inject(belief_at(u, list(CELLS).index((0, 0)), step=1))
    for _ in range(200):
        if bus.of_type(MoveTo):
            break
        stop.wait(0.02)
    stop.set()
    t.join(5)
    assert bus.of_type(Decision) and bus.of_type(MoveTo)
