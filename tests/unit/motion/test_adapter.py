"""The motion adapter: tick protocol, resend, realtime zeros, cancellation, liveliness (FakeBus)."""

from __future__ import annotations

import threading
import time

from runtime.service import run_service
from schemas.base import Point2D, Pose2D
from schemas.motion import MoveResult, MoveStatus, Twist
from schemas.planner import MoveTo
from services.motion.adapter import SPEC, MotionHandler
from services.motion.config import MotionConfig
from tests.fakes import FakeBus
from tests.unit.motion.gridsim import GridWorld, KinematicSim


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def move(goal_id: int = 1, x: float = 1.0, y: float = 0.0) -> MoveTo:
    return MoveTo(goal_id=goal_id, waypoints=[Point2D(x_m=x, y_m=y)],
                  believed_start=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0), action=2, target_place_id=5)


def open_sim() -> KinematicSim:
    return KinematicSim(GridWorld.from_boxes(6, 6, []), 1.0, 3.0, 0.0, beams=90)


def deliver(handler: MotionHandler, sim: KinematicSim) -> list:
    return list(handler.handle(sim.odometry())) + list(handler.handle(sim.scan()))


def twists(out: list) -> list[Twist]:
    return [m for m in out if isinstance(m, Twist)]


def results(out: list) -> list[MoveResult]:
    return [m for m in out if isinstance(m, MoveResult)]


def drive_until_result(handler: MotionHandler, sim: KinematicSim, first: list, max_ticks: int = 400):
    out = first
    for _ in range(max_ticks):
        tw = twists(out)
        assert len(tw) == 1 and tw[0].tick == sim.tick, "exactly one Twist for the current tick"
        if results(out):
            return results(out)[0], tw[0]
        sim.step(tw[0].v_mps, tw[0].w_radps)
        out = deliver(handler, sim)
    raise AssertionError("no result")


def test_spec_declares_the_contract():
    assert SPEC.name == "motion" and SPEC.watch_alive
    assert set(SPEC.latest_only) <= set(SPEC.subscribes)
    assert {c.__name__ for c in SPEC.publishes} == {"Twist", "MoveResult"}


def test_lockstep_one_twist_per_tick_until_the_result():
    handler = MotionHandler(MotionConfig(), clock=FakeClock())
    sim = open_sim()
    assert list(handler.handle(move())) == []  # no odometry yet: the goal waits
    assert list(handler.handle(sim.odometry())) == []  # no scan of this tick yet
    first = list(handler.handle(sim.scan()))
    assert list(handler.handle(sim.scan())) == []  # the tick is answered once
    result, last = drive_until_result(handler, sim, first)
    assert result.status is MoveStatus.REACHED and result.goal_id == 1
    assert (result.action, result.target_place_id) == (2, 5)
    assert (last.v_mps, last.w_radps) == (0.0, 0.0)
    assert result.tick == last.tick == sim.tick
    # idle in lockstep: time stands still, nothing is sent for later ticks
    sim.step(0.0, 0.0)
    assert deliver(handler, sim) == []
    assert list(handler.handle(move())) == []  # the finished goal's duplicate is ignored


def test_realtime_idle_sends_zero_on_every_new_tick():
    handler = MotionHandler(MotionConfig(clock="realtime"), clock=FakeClock())
    sim = open_sim()
    for _ in range(3):
        out = twists(deliver(handler, sim))
        assert len(out) == 1 and out[0].tick == sim.tick and out[0].v_mps == 0.0 and out[0].w_radps == 0.0
        sim.step(0.2, 0.0)


def test_resend_after_wall_clock_silence_only():
    clock = FakeClock()
    handler = MotionHandler(MotionConfig(), clock=clock)
    sim = open_sim()
    handler.handle(move())
    first = twists(deliver(handler, sim))[0]
    clock.now += 0.2
    assert list(handler.on_idle(clock.now)) == []
    clock.now += 0.4
    assert list(handler.on_idle(clock.now)) == [first]
    clock.now += 0.1
    assert list(handler.on_idle(clock.now)) == []  # the resend restarted the timer


def test_missing_scan_steps_on_the_previous_one_after_the_resend_period_in_realtime():
    clock = FakeClock()
    handler = MotionHandler(MotionConfig(clock="realtime"), clock=clock)
    sim = open_sim()
    handler.handle(move(x=2.0))
    tw = twists(deliver(handler, sim))[0]
    sim.step(tw.v_mps, tw.w_radps)
    assert list(handler.handle(sim.odometry())) == []  # the scan of tick 1 is lost
    clock.now += 0.6
    out = twists(handler.on_idle(clock.now))
    assert len(out) == 1 and out[0].tick == 1


def test_in_lockstep_a_missing_scan_is_waited_for_however_long_it_takes():
    """Before: after 0.5 s of wall clock motion stepped on the previous scan, so a loaded machine drove
    differently (issue 17, finding 7). Now the tick waits for its own scan (the simulator re-publishes it)."""
    clock = FakeClock()
    handler = MotionHandler(MotionConfig(), clock=clock)
    sim = open_sim()
    handler.handle(move(x=2.0))
    tw = twists(deliver(handler, sim))[0]
    sim.step(tw.v_mps, tw.w_radps)
    assert list(handler.handle(sim.odometry())) == []  # the scan of tick 1 is late
    for _ in range(5):
        clock.now += 0.6
        assert twists(handler.on_idle(clock.now)) == []
    late = twists(list(handler.handle(sim.scan())))
    assert len(late) == 1 and late[0].tick == 1


def test_newer_goal_cancels_the_current_one():
    handler = MotionHandler(MotionConfig(), clock=FakeClock())
    sim = open_sim()
    handler.handle(move(goal_id=1, x=2.0))
    for _ in range(5):
        tw = twists(deliver(handler, sim))[0]
        sim.step(tw.v_mps, tw.w_radps)
    handler.handle(sim.odometry())
    out = list(handler.handle(move(goal_id=2, x=0.0, y=1.0)))
    cancelled = results(out)
    assert len(cancelled) == 1 and cancelled[0].status is MoveStatus.CANCELLED and cancelled[0].goal_id == 1
    assert "superseded" in cancelled[0].failure_reason
    first = twists(list(handler.handle(sim.scan())))
    assert len(first) == 1 and first[0].v_mps <= 0.1  # the new goal starts from rest
    result, _ = drive_until_result(handler, sim, first)
    assert result.goal_id == 2 and result.status is MoveStatus.REACHED


def test_planner_liveliness_lost_cancels_and_stops():
    clock = FakeClock()
    handler = MotionHandler(MotionConfig(), clock=clock)
    sim = open_sim()
    handler.handle(move(x=2.0))
    tw = twists(deliver(handler, sim))[0]
    assert list(handler.on_alive("planner", True)) == []
    assert list(handler.on_alive("belief", False)) == []
    assert list(handler.on_alive("planner", False)) == [], "a grace period first"
    sim.step(tw.v_mps, tw.w_radps)
    assert deliver(handler, sim) == [], "lockstep: the tick is held while the planner is away"
    clock.now += 1.9
    assert results(list(handler.on_idle(clock.now))) == []
    clock.now += 0.1
    out = list(handler.on_idle(clock.now))
    assert [r.status for r in results(out)] == [MoveStatus.CANCELLED]
    assert "liveliness" in results(out)[0].failure_reason
    stop = twists(out)
    assert len(stop) == 1 and stop[0].tick == sim.tick and stop[0].v_mps == 0.0 and stop[0].w_radps == 0.0
    sim.step(0.0, 0.0)
    assert deliver(handler, sim) == []


def test_a_planner_token_back_within_the_grace_cancels_nothing():
    """Motion's own session dropped during a stall: the planner's token goes and comes back at once."""
    clock = FakeClock()
    handler = MotionHandler(MotionConfig(), clock=clock)
    sim = open_sim()
    handler.handle(move(x=2.0))
    tw = twists(deliver(handler, sim))[0]
    assert list(handler.on_alive("planner", False)) == []
    sim.step(tw.v_mps, tw.w_radps)
    assert deliver(handler, sim) == [], "held"
    clock.now += 0.5
    resumed = twists(list(handler.on_alive("planner", True)))
    assert len(resumed) == 1 and resumed[0].tick == sim.tick and resumed[0].v_mps > 0, "the held tick answered"
    clock.now += 5.0
    assert results(list(handler.on_idle(clock.now))) == []
    assert handler.state.goal is not None and handler.state.goal.goal_id == 1


def test_tick_going_back_cancels_the_goal():
    handler = MotionHandler(MotionConfig(), clock=FakeClock())
    sim = open_sim()
    handler.handle(move(x=2.0))
    for _ in range(3):
        tw = twists(deliver(handler, sim))[0]
        sim.step(tw.v_mps, tw.w_radps)
    restarted = open_sim()
    out = list(handler.handle(restarted.odometry()))
    assert [r.status for r in results(out)] == [MoveStatus.CANCELLED]


def wait_for(predicate, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.002)
    return False


def test_run_service_drives_a_goal_over_the_fake_bus():
    bus = FakeBus()
    stop = threading.Event()
    ready = threading.Event()
    thread = threading.Thread(target=run_service, args=(bus, SPEC, MotionHandler(MotionConfig())),
                              kwargs={"stop": stop, "ready": ready.set, "health_period_s": 60.0}, daemon=True)
    thread.start()
    try:
        assert ready.wait(5)
        bus.set_alive("planner", True)
        sim = open_sim()
        bus.inject(move(goal_id=7, x=0.6))
        for _ in range(300):
            bus.inject(sim.odometry())
            bus.inject(sim.scan())
            tick = sim.tick
            assert wait_for(lambda tick=tick: any(t.tick == tick for t in bus.of_type(Twist))), f"no Twist at {tick}"
            if bus.of_type(MoveResult):
                break
            tw = [t for t in bus.of_type(Twist) if t.tick == tick][0]
            sim.step(tw.v_mps, tw.w_radps)
        (result,) = bus.of_type(MoveResult)
        assert result.goal_id == 7 and result.status is MoveStatus.REACHED
        ticks = [t.tick for t in bus.of_type(Twist)]
        assert sorted(set(ticks)) == list(range(len(set(ticks))))  # every tick answered (resends repeat one)
        bus.set_alive("planner", False)  # idle: nothing to cancel
    finally:
        stop.set()
        thread.join(5)
