"""Bus adapter of the motion service: the lockstep tick protocol, results and the safety stop.

No control logic here: ``services.motion.controller`` decides every command. The adapter pairs the
``LaserScan`` and ``Odometry`` of a tick, answers each tick at most once with ``Twist(tick=k)``,
resends the last ``Twist`` after ``resend_period_s`` of wall-clock silence (harmless: the simulator
ignores a Twist for another tick) and publishes each ``MoveResult``.

Safety: when a goal ends or is superseded the next command is zero. While the planner's liveliness
token is away the robot holds: in ``lockstep`` no tick is answered (simulated time stands still), in
``realtime`` every tick gets a zero ``Twist``; a token back within ``planner_lost_grace_s`` (wall
clock: a fault timer) lets the goal go on exactly where it was, as after motion's own session
dropped during a stall or a router restart, so the timer never changes what is decided; one gone
longer cancels the goal. In ``lockstep`` nothing is sent while no goal
is active (simulated time stands still); in ``realtime`` a zero ``Twist`` goes out on every new tick while idle.

Determinism: in ``lockstep`` a tick is answered only with its own scan. A tick whose scan has not
come waits for it (the simulator re-publishes its tick while nobody drives), so how fast the machine
is never changes a command; in ``realtime`` (where the world does not wait) a tick whose scan is late
is answered from the previous scan, or with a stop.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable

from runtime.bus import Bus
from runtime.service import Handler, ServiceSpec
from schemas.base import Message
from schemas.motion import MoveResult, Twist
from schemas.planner import MoveTo
from schemas.simulator import LaserScan, Odometry
from services.motion import controller
from services.motion.config import MotionConfig
from services.motion.errors import UnexpectedMessage

log = logging.getLogger(__name__)

SPEC = ServiceSpec(
    name="motion",
    subscribes=(MoveTo, LaserScan, Odometry),
    latest_only=(LaserScan, Odometry),
    publishes=(Twist, MoveResult),
    watch_alive=True,
    republish=(MoveResult,),
)


class MotionHandler:
    """Drives ``MoveTo`` goals through the controller core, one ``Twist`` per simulator tick.

    Args:
        config: Service configuration.
        clock: Wall clock in seconds (monotonic), only for the resend timer.
    """

    def __init__(self, config: MotionConfig, *, clock: Callable[[], float] = time.monotonic):
        self.config = config
        self.clock = clock
        self.state = controller.initial_state()
        self.scan: LaserScan | None = None
        self.odom: Odometry | None = None
        self.pending: MoveTo | None = None
        self.last_twist: Twist | None = None
        self.last_sent_s = 0.0
        self.odom_arrived_s = 0.0
        self.stop_pending = False
        self.finished_goal_id: int | None = None
        self._stale_logged = False
        self.planner_lost_s: float | None = None  # when the planner's token went, while it is away

    # --- Handler ------------------------------------------------------------------------------

    def handle(self, msg: Message) -> Iterable[Message]:
        """Dispatch one message; return what to publish."""
        match msg:
            case MoveTo():
                return self._on_move(msg)
            case Odometry():
                return self._on_odometry(msg)
            case LaserScan():
                self.scan = msg
                return self._maybe_step()
        raise UnexpectedMessage(type(msg).__name__)

    def on_idle(self, now_s: float) -> Iterable[Message]:
        """Cancel a goal whose planner is gone; resend the last Twist after silence; answer a late tick."""
        if self.planner_lost_s is not None and self.clock() - self.planner_lost_s >= self.config.planner_lost_grace_s:
            self.planner_lost_s = None
            self.pending = None
            self.finished_goal_id = None
            if self.state.goal is not None and self.odom is not None:
                log.warning("motion: planner liveliness lost for %.1f s; cancelling goal %d",
                            self.config.planner_lost_grace_s, self.state.goal.goal_id)
                return self._cancel("planner liveliness lost")
        odom = self.odom
        if odom is None or self._holding():
            return []
        if self._tick_unanswered(odom) and now_s - self.odom_arrived_s >= self.config.resend_period_s:
            if self.config.clock != "realtime":
                return []  # lockstep: wait for the tick's own scan (idle: time stands still)
            if self.scan is not None and self.scan.tick >= odom.tick - 1:
                if not self._stale_logged:
                    log.warning("motion: no scan for tick %d; stepping on the scan of tick %d",
                                odom.tick, self.scan.tick)
                    self._stale_logged = True
                return self._step(self.scan, odom)
            if self.state.goal is not None or self.stop_pending or self.config.clock == "realtime":
                self.stop_pending = False
                return [self._send(Twist(stamp_ns=odom.stamp_ns, tick=odom.tick, v_mps=0.0, w_radps=0.0))]
            return []
        twist = self.last_twist
        if (twist is not None and twist.tick == odom.tick
                and now_s - self.last_sent_s >= self.config.resend_period_s):
            return [self._send(twist)]
        return []

    def on_alive(self, service: str, alive: bool) -> Iterable[Message]:
        """Note when the planner's liveliness token goes (``on_idle`` cancels after the grace) or comes back."""
        if service != self.config.planner_service:
            return []
        if alive:
            if self.planner_lost_s is not None:
                log.info("motion: planner liveliness back within the grace period; the goal goes on")
            self.planner_lost_s = None
            return self._maybe_step()
        self.planner_lost_s = self.clock()
        return self.on_idle(self.clock()) if self.config.planner_lost_grace_s == 0 else []

    # --- internals ----------------------------------------------------------------------------

    def _on_move(self, move: MoveTo) -> list[Message]:
        if move.goal_id == self.finished_goal_id or (
                self.state.goal is not None and self.state.goal.goal_id == move.goal_id):
            log.debug("motion: duplicate MoveTo %d ignored", move.goal_id)
            return []
        if self.odom is None:
            self.pending = move
            return []
        return self._start(move) + self._maybe_step()

    def _start(self, move: MoveTo) -> list[Message]:
        assert self.odom is not None
        self.pending = None
        self.state, cancelled = controller.start_goal(self.state, move, self.odom, config=self.config.controller)
        log.info("motion: goal %d started (%d waypoints)", move.goal_id, len(move.waypoints))
        if cancelled is None:
            return []
        self.finished_goal_id = cancelled.goal_id
        return [cancelled]

    def _on_odometry(self, odom: Odometry) -> list[Message]:
        out: list[Message] = []
        previous = self.odom
        if previous is not None and odom.tick < previous.tick:
            log.warning("motion: tick went back from %d to %d (simulator restarted)", previous.tick, odom.tick)
            if self.state.goal is not None:
                out += self._cancel("simulator restarted (tick went back)", odom=previous)
            self.last_twist = None
            self.stop_pending = False
        self.odom = odom
        self.odom_arrived_s = self.clock()
        if self.pending is not None:
            out += self._start(self.pending)
        return out + self._maybe_step()

    def _cancel(self, reason: str, *, odom: Odometry | None = None) -> list[Message]:
        odom = odom or self.odom
        assert odom is not None
        self.state, result = controller.cancel_goal(self.state, odom, reason=reason, config=self.config.controller)
        out: list[Message] = []
        if result is not None:
            self.finished_goal_id = result.goal_id
            out.append(result)
        if self._tick_unanswered(odom):
            out.append(self._send(Twist(stamp_ns=odom.stamp_ns, tick=odom.tick, v_mps=0.0, w_radps=0.0)))
        else:
            self.stop_pending = True
        return out

    def _tick_unanswered(self, odom: Odometry) -> bool:
        return self.last_twist is None or odom.tick > self.last_twist.tick

    def _holding(self) -> bool:
        """Whether a goal waits for its planner's token to come back (within the grace)."""
        return self.planner_lost_s is not None and self.state.goal is not None

    def _maybe_step(self) -> list[Message]:
        odom, scan = self.odom, self.scan
        if odom is None or scan is None or scan.tick != odom.tick or not self._tick_unanswered(odom):
            return []
        if self._holding():
            if self.config.clock != "realtime":
                return []  # lockstep: hold the tick; simulated time stands still until the planner is back
            return [self._send(Twist(stamp_ns=odom.stamp_ns, tick=odom.tick, v_mps=0.0, w_radps=0.0))]
        self._stale_logged = False
        return self._step(scan, odom)

    def _step(self, scan: LaserScan, odom: Odometry) -> list[Message]:
        if self.state.goal is None:
            if self.stop_pending or self.config.clock == "realtime":
                self.stop_pending = False
                return [self._send(Twist(stamp_ns=odom.stamp_ns, tick=odom.tick, v_mps=0.0, w_radps=0.0))]
            return []
        out = controller.step(self.state, scan, odom, config=self.config.controller)
        self.state = out.state
        self.stop_pending = False
        messages: list[Message] = []
        if out.result is not None:
            self.finished_goal_id = out.result.goal_id
            log.info("motion: goal %d %s after %.1f s %s", out.result.goal_id, out.result.status.value,
                     out.result.duration_s, out.result.failure_reason)
            messages.append(out.result)
        messages.append(self._send(out.twist))
        return messages

    def _send(self, twist: Twist) -> Twist:
        self.last_twist = twist
        self.last_sent_s = self.clock()
        return twist


def build(config: MotionConfig, bus: Bus) -> tuple[ServiceSpec, Handler]:
    """The service's spec and handler (``service_main`` calls this with the open bus)."""
    return SPEC, MotionHandler(config)
