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
