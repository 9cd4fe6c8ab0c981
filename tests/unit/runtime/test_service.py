import threading

import pytest

from runtime.service import ServiceSpec, run_service
from schemas.codec import encode
from schemas.health import Health
from schemas.motion import Twist
from schemas.simulator import CameraFrames, CameraRequest, Odometry
from tests.contract.examples import EXAMPLES
from tests.fakes import FakeBus

SPEC = ServiceSpec(name="echo", subscribes=(Twist,), publishes=(Odometry,), serves=((CameraRequest, CameraFrames),))


class Echo:
    def __init__(self):
        self.seen = []

    def handle(self, msg):
        self.seen.append(msg)
        if msg.v_mps < 0:
            raise RuntimeError("negative speed is a bug in this handler")
        return [Odometry(tick=msg.tick + 1, odom_x_m=msg.v_mps, odom_y_m=0, odom_yaw_rad=0, v_mps=0, w_radps=0)]

    def serve(self, request):
        return EXAMPLES[CameraFrames]


def run_in_thread(bus, handler, spec=SPEC):
    stop, ready = threading.Event(), threading.Event()
    result = {}
    t = threading.Thread(target=lambda: result.update(c=run_service(bus, spec, handler, stop=stop, ready=ready.set,
                                                                    health_period_s=0.05)))
    t.start()
    assert ready.wait(5)
    return stop, t, result


def wait_for(predicate, timeout=5.0):
    import time
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


@pytest.mark.timeout(20)
def test_loop_handles_publishes_and_counts_rejections():
    bus = FakeBus()
    handler = Echo()
    stop, thread, result = run_in_thread(bus, handler)
    assert "echo" in bus.alive
    bus.inject(Twist(tick=3, v_mps=0.2, w_radps=0.0))
    key = Twist.key("tb3")
    bus.inject_raw(key, b"\x00garbage", "application/msgpack;motion.Twist/1")
    bus.inject_raw(key, encode(EXAMPLES[Odometry])[0], "application/msgpack;sim.Odometry/1")
    bus.inject(Twist(tick=4, v_mps=-0.1, w_radps=0.0))  # the handler raises: the loop goes on
    bus.inject(Twist(tick=5, v_mps=0.1, w_radps=0.0))
    assert wait_for(lambda: len(bus.of_type(Odometry)) == 2)
    assert [o.tick for o in bus.of_type(Odometry)] == [4, 6]
    reply = bus.ask(CameraRequest())
    assert wait_for(lambda: reply.message is not None)
    assert wait_for(lambda: any(h.rejected_total == 2 and h.handler_errors == 1 for h in bus.of_type(Health)))
    stop.set()
    thread.join(5)
    assert not thread.is_alive()
    counters = result["c"]
    assert counters.rejected == {f"{key}|decode": 1, f"{key}|schema": 1}
    assert "echo" not in bus.alive


@pytest.mark.timeout(20)
def test_latest_only_keeps_the_newest():
    bus = FakeBus()
    spec = ServiceSpec(name="echo", subscribes=(Twist,), latest_only=(Twist,))
    gate = threading.Event()

    class Slow(Echo):
        def handle(self, msg):
            gate.wait(5)
            return super().handle(msg)

    handler = Slow()
    stop, thread, _ = run_in_thread(bus, handler, spec)
    for tick in range(10):
        bus.inject(Twist(tick=tick, v_mps=0.1, w_radps=0.0))
    gate.set()
    assert wait_for(lambda: handler.seen and handler.seen[-1].tick == 9)
    stop.set()
    thread.join(5)
    assert len(handler.seen) <= 3


@pytest.mark.timeout(20)
def test_the_last_event_is_published_again_after_a_quiet_period():
    bus = FakeBus()
    spec = ServiceSpec(name="echo", subscribes=(Twist,), publishes=(Odometry,), republish=(Odometry,),
                       republish_period_s=0.2)
    stop, thread, _ = run_in_thread(bus, Echo(), spec)
    bus.inject(Twist(tick=1, v_mps=0.1, w_radps=0.0))
    assert wait_for(lambda: len(bus.of_type(Odometry)) >= 3)
    assert {o.tick for o in bus.of_type(Odometry)} == {2}
    stop.set()
    thread.join(5)


class Picky(Echo):
    """Refuses a Twist for a tick far ahead (a meaning check), stops on a disk failure, hangs on tick 7."""

    def __init__(self, release=None):
        super().__init__()
        self.release = release

    def handle(self, msg):
        from schemas.errors import InputRejected, ServiceFailure
        if msg.tick > 1000:
            raise InputRejected(f"tick {msg.tick} is far ahead", kind="tick_window")
        if msg.tick == 13:
            raise ServiceFailure("cannot save to /full: No space left on device (ENOSPC)")
        if msg.tick == 7 and self.release is not None:
            self.release.wait(5)
        return super().handle(msg)


@pytest.mark.timeout(20)
def test_a_meaningless_message_is_counted_like_a_malformed_one():
    bus = FakeBus()
    handler = Picky()
    stop, thread, result = run_in_thread(bus, handler)
    bus.inject(Twist(tick=10**9, v_mps=0.2, w_radps=0.0))
    bus.inject(Twist(tick=4, v_mps=0.2, w_radps=0.0))
    assert wait_for(lambda: len(bus.of_type(Odometry)) == 1)
    stop.set()
    thread.join(5)
    counters = result["c"]
    assert counters.rejected == {f"{Twist.key('tb3')}|tick_window": 1}
    assert counters.handler_errors == 0


@pytest.mark.timeout(20)
def test_a_handler_past_its_budget_is_logged_with_its_input(caplog):
    import dataclasses
    bus = FakeBus()
    release = threading.Event()
    spec = dataclasses.replace(SPEC, handler_budget_s=0.1)
    stop, thread, result = run_in_thread(bus, Picky(release), spec)
    with caplog.at_level("WARNING", logger="runtime.service"):
        bus.inject(Twist(tick=7, v_mps=0.25, w_radps=0.0))
        assert wait_for(lambda: "budget" in caplog.text)
        release.set()
        assert wait_for(lambda: len(bus.of_type(Odometry)) == 1)
    stop.set()
    thread.join(5)
    assert "handle(Twist) has run for" in caplog.text and "Twist(stamp_ns=0, tick=7, v_mps=0.25" in caplog.text
    assert result["c"].slow_handlers == 1


@pytest.mark.timeout(20)
def test_a_service_failure_stops_the_loop_and_health_says_why():
    import os
    bus = FakeBus()
    read_fd, write_fd = os.pipe()
    stop, ready = threading.Event(), threading.Event()
    result = {}
    t = threading.Thread(target=lambda: result.update(c=run_service(
        bus, SPEC, Picky(), stop=stop, ready=ready.set, health_period_s=0.05, heartbeat_fd=write_fd)))
    t.start()
    assert ready.wait(5)
    bus.inject(Twist(tick=13, v_mps=0.2, w_radps=0.0))
    t.join(5)
    assert not t.is_alive(), "the loop must stop by itself"
    assert "ENOSPC" in result["c"].failure
    assert bus.of_type(Health)[-1].error == "echo: cannot save to /full: No space left on device (ENOSPC)"
    os.set_blocking(read_fd, False)
    beats = os.read(read_fd, 4096)
    assert beats.startswith(b".") and beats.endswith(b"Fecho: cannot save to /full: No space left on device (ENOSPC)\n")
    os.close(read_fd)
    os.close(write_fd)
