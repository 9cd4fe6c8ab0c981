"""The one service loop every cogmap service runs.

``run_service`` declares the service's liveliness token ``cogmap/<robot>/alive/<name>``, subscribes
to what it consumes, and runs a single-threaded loop: zenoh callbacks only decode and push onto one
inbox, the main thread pops, calls the adapter, and publishes what it returns. Health counters go
out every ``health_period_s``. A malformed or wrong-schema payload is counted and logged once per
(key, error kind) and never stops the service; so is a well-formed message the adapter refuses as
meaningless (``InputRejected``: a step far outside its window, an impossible odometry jump).
SIGTERM and SIGINT end the loop cleanly.

Watchdogs: a handler call that runs past ``ServiceSpec.handler_budget_s`` is logged once, with a
summary of its input, by a watcher thread (and counted in ``Health.slow_handlers``); the loop
writes a beat to the file descriptor in ``COGMAP_HEARTBEAT_FD`` (set by the supervisor) whenever it
publishes ``Health``, so a loop that stops (a handler that never returns, a SIGSTOP) is restarted
by the supervisor. A ``ServiceFailure`` (a full or read-only disk) ends the loop: ``Health.error``
says why, the beat pipe carries the same line, and the process exits with ``EXIT_FAILED``.

Adapters implement ``Handler``: ``handle(msg)`` returns the messages to publish. Optional hooks:
``serve(request) -> reply`` for queryables, ``on_idle(now_s)`` called at least every
``idle_period_s`` (timers, realtime clocks), ``on_alive(service, alive)`` for liveliness changes,
``on_start()`` and ``on_stop()``.

One process may serve several robots (a fleet's simulator hosts every robot of one world): its
handler's ``lanes()`` hook returns one ``Lane`` (robot id, spec, handler) per further robot, and
``run_lanes`` runs each lane's loop in its own thread on a bus of that robot over the same session,
so each robot's keys, queryables, tokens and ``Health`` are what a service of its own would have.
All lanes stop together.
"""

from __future__ import annotations

import logging
import os
import queue
import resource
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from runtime.bus import Bus, Closeable, Responder
from schemas.base import Message
from schemas.codec import CodecError
from schemas.errors import CogmapError, InputRejected, ServiceFailure
from schemas.health import Health

log = logging.getLogger(__name__)

INBOX_SIZE = 4096


class Handler(Protocol):
    """The adapter of a service: messages in, messages out."""

    def handle(self, msg: Message) -> Iterable[Message]:
        """Handle one message; return what to publish."""
        ...


@dataclass(frozen=True)
class ServiceSpec:
    """What a service speaks; read by the loop, the conformance tests and ``ARCHITECTURE.md``.

    Attributes:
        name: Service name, one key segment (``"belief"``).
        subscribes: Message classes delivered to ``handle`` in arrival order.
        publishes: Message classes the service publishes (documentation and conformance).
        serves: ``(request, reply)`` classes of the queryables answered by ``serve``.
        latest_only: Subset of ``subscribes`` where only the newest message matters (sensor streams).
        watch_alive: Whether ``on_alive`` should hear liveliness changes.
        idle_period_s: Longest wait before ``on_idle`` runs.
        republish: Event classes whose last message is published again after ``republish_period_s``
            without a newer one, so that a message lost with a crashed consumer or router is delivered
            once it is back. Their consumers must be idempotent (they skip a goal id or step they handled).
        republish_period_s: Quiet time before a republish.
        handler_budget_s: A handler call running longer than this is logged with its input.
        subscribes_all_robots: Message classes delivered from every robot's key (``cogmap/*/...``), for
            a fleet's robots to hear each other (a planner, the other planners' ``Intent``).
    """

    name: str
    subscribes: tuple[type[Message], ...] = ()
    publishes: tuple[type[Message], ...] = ()
    serves: tuple[tuple[type[Message], type[Message]], ...] = ()
    latest_only: tuple[type[Message], ...] = ()
    watch_alive: bool = False
    idle_period_s: float = 0.1
    republish: tuple[type[Message], ...] = ()
    republish_period_s: float = 2.0
    handler_budget_s: float = 5.0
    subscribes_all_robots: tuple[type[Message], ...] = ()


@dataclass(frozen=True)
class Lane:
    """One more robot a multi-robot process serves: its id, what it speaks, its handler."""

    robot_id: str
    spec: ServiceSpec
    handler: Handler


@dataclass
class Counters:
    """Health counters of a running service."""

    started_s: float = field(default_factory=time.monotonic)
    handled: int = 0
    published: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    dropped: int = 0
    handler_errors: int = 0
    slow_handlers: int = 0
    failure: str = ""
    latencies_ms: deque[float] = field(default_factory=lambda: deque(maxlen=256))

    def health(self, spec: ServiceSpec, *, inbox_depth: int, connected: bool) -> Health:
        """A ``Health`` message of these counters, with what ``spec`` declares."""
        lat = sorted(self.latencies_ms)
        return Health(
            service=spec.name,
            pid=os.getpid(),
            uptime_s=time.monotonic() - self.started_s,
            handled=self.handled,
            published=self.published,
            rejected_total=sum(self.rejected.values()),
            rejected=dict(self.rejected),
            dropped=self.dropped,
            handler_errors=self.handler_errors,
            inbox_depth=inbox_depth,
            handle_ms_p50=lat[len(lat) // 2] if lat else 0.0,
            handle_ms_max=lat[-1] if lat else 0.0,
            handle_ms_p99=lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else 0.0,
            rss_peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,  # KiB on Linux
            connected=connected,
            subscribes=[c.SCHEMA for c in spec.subscribes],
            publishes=[c.SCHEMA for c in spec.publishes],
            serves=[req.SCHEMA for req, _ in spec.serves],
            slow_handlers=self.slow_handlers,
            error=self.failure[:500],
        )


class _Inbox:
    """One queue for events plus keep-latest slots for sensor streams."""

    def __init__(self, latest_only: Sequence[type[Message]], counters: Counters):
        self.queue: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=INBOX_SIZE)
        self.latest_types = set(latest_only)
        self.latest: dict[type[Message], Message] = {}
        self.pending: set[type[Message]] = set()
        self.lock = threading.Lock()
        self.counters = counters
        self._overflow_logged = False

    def put(self, kind: str, item: Any) -> None:
        try:
            self.queue.put_nowait((kind, item))
        except queue.Full:
            self.counters.dropped += 1
            if not self._overflow_logged:
                log.error("inbox full (%d): dropping %s; data is being lost", INBOX_SIZE, kind)
                self._overflow_logged = True

    def put_message(self, msg: Message) -> None:
        cls = type(msg)
        if cls in self.latest_types:
            with self.lock:
                self.latest[cls] = msg
                if cls in self.pending:
                    return
                self.pending.add(cls)
            self.put("latest", cls)
        else:
            self.put("msg", msg)

    def take_latest(self, cls: type[Message]) -> Message:
        with self.lock:
            self.pending.discard(cls)
            return self.latest[cls]


class _QueryItem:
    def __init__(self, request: Message, responder: Responder):
        self.request = request
        self.responder = responder


def summarise(msg: Any, *, limit: int = 300) -> str:
    """A one-line summary of a message for logs: its class and scalar fields (sizes of the rest).

    Examples:
        >>> from schemas.motion import Twist
        >>> summarise(Twist(tick=3, v_mps=0.2, w_radps=0.0))
        'Twist(stamp_ns=0, tick=3, v_mps=0.2, w_radps=0.0)'
    """
    if not isinstance(msg, Message):
        return repr(msg)[:limit]
    parts = []
    for name, value in msg:
        if isinstance(value, bool | int | float | str) or value is None:
            parts.append(f"{name}={value!r}" if isinstance(value, str) else f"{name}={value}")
        elif isinstance(value, bytes):
            parts.append(f"{name}=<{len(value)} bytes>")
        elif isinstance(value, list | tuple | dict):
            parts.append(f"{name}=<{len(value)} items>")
        elif hasattr(value, "model_dump"):
            inner = ", ".join(f"{k}={v}" for k, v in value.model_dump().items()
                              if isinstance(v, bool | int | float) or v is None)
            parts.append(f"{name}=({inner})")
    text = f"{type(msg).__name__}({', '.join(parts)})"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _Heartbeat:
    """The beat pipe to the supervisor (``COGMAP_HEARTBEAT_FD``); silent when there is none."""

    def __init__(self, fd: int | None):
        self.fd = fd
        if fd is not None:
            try:
                os.set_blocking(fd, False)
            except OSError:
                self.fd = None

    @classmethod
    def from_env(cls) -> _Heartbeat:
        text = os.environ.get("COGMAP_HEARTBEAT_FD", "")
        return cls(int(text) if text.isdigit() else None)

    def _write(self, data: bytes) -> None:
        if self.fd is None:
            return
        try:
            os.write(self.fd, data)
        except OSError:  # a full pipe (the supervisor is busy) or a closed one: nothing to do
            pass

    def beat(self) -> None:
        self._write(b".")

    def fail(self, text: str) -> None:
        self._write(b"F" + text.replace("\n", " ").encode()[:2000] + b"\n")


class _Busy:
    """What the main loop is running now, for the budget watcher."""

    def __init__(self, what: str, summary: Callable[[], str]):
        self.what = what
        self.summary = summary
        self.t0 = time.monotonic()
        self.reported = False


def _watch_budget(spec: ServiceSpec, current: list[_Busy | None], counters: Counters,
                  stop: threading.Event) -> None:
    """Log a handler call that runs past the budget, once, with its input (a daemon thread)."""
    budget = spec.handler_budget_s
    period = max(0.05, min(1.0, budget / 4.0))
    while not stop.wait(period):
        busy = current[0]
        if busy is None or busy.reported:
            continue
        elapsed = time.monotonic() - busy.t0
        if elapsed > budget:
            busy.reported = True
            counters.slow_handlers += 1
            log.warning("%s: %s has run for %.1f s (budget %.1f s); input: %s", spec.name, busy.what, elapsed,
                        budget, busy.summary())


def install_stop_signals(stop: threading.Event) -> None:
    """Set ``stop`` on SIGTERM and SIGINT (main thread only; ignored elsewhere)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())


def run_service(
    bus: Bus,
    spec: ServiceSpec,
    handler: Handler,
    *,
    stop: threading.Event | None = None,
    health_period_s: float = 1.0,
    ready: Callable[[], None] | None = None,
    heartbeat_fd: int | None = None,
) -> Counters:
    """Run ``handler`` on ``bus`` until ``stop`` is set (or SIGTERM/SIGINT in the main thread).

    Args:
        bus: The bus to use (a ``ZenohBus`` in processes, a ``FakeBus`` in unit tests).
        spec: What the service speaks.
        handler: The adapter.
        stop: Event that ends the loop; a new one bound to SIGTERM/SIGINT if None.
        health_period_s: Period of ``Health`` messages.
        ready: Called once everything is declared (tests use it as a barrier).
        heartbeat_fd: Where to write beats (default: ``COGMAP_HEARTBEAT_FD`` from the environment).

    Returns:
        The final counters; ``failure`` is set when a ``ServiceFailure`` stopped the loop.
    """
    if stop is None:
        stop = threading.Event()
        install_stop_signals(stop)
    counters = Counters()
    inbox = _Inbox(spec.latest_only, counters)
    logged: set[tuple[str, str]] = set()
    heart = _Heartbeat(heartbeat_fd) if heartbeat_fd is not None else _Heartbeat.from_env()

    def on_reject(key: str, exc: CodecError | InputRejected) -> None:
        label = f"{key}|{exc.kind}"
        counters.rejected[label] = counters.rejected.get(label, 0) + 1
        if (key, exc.kind) not in logged:
            logged.add((key, exc.kind))
            log.warning("%s: rejected a payload on %s (%s): %s; counting further ones", spec.name, key, exc.kind, exc)

    declared: list[Closeable] = []
    for cls in spec.subscribes:
        declared.append(bus.subscribe(cls, inbox.put_message, on_reject))
    for cls in spec.subscribes_all_robots:
        declared.append(bus.subscribe(cls, inbox.put_message, on_reject, robot="*"))
    serve = getattr(handler, "serve", None)
    for request_cls, _reply_cls in spec.serves:
        if serve is None:
            raise TypeError(f"{spec.name}: spec serves {request_cls.__name__} but the handler has no serve()")
        declared.append(bus.serve(request_cls, lambda req, resp: inbox.put("query", _QueryItem(req, resp)), on_reject))
    on_alive = getattr(handler, "on_alive", None)
    if spec.watch_alive and on_alive is not None:
        declared.append(bus.watch_alive(lambda name, alive: inbox.put("alive", (name, alive))))
    token = bus.declare_alive(spec.name)
    log.info("%s: up (robot %s, pid %d)", spec.name, bus.robot_id, os.getpid())

    last_events: dict[type[Message], tuple[Message, float]] = {}
    republished = set(spec.republish)

    def publish_all(messages: Iterable[Message] | None) -> None:
        for out in messages or ():
            bus.publish(out)
            counters.published += 1
            if type(out) in republished:
                last_events[type(out)] = (out, time.monotonic())

    current: list[_Busy | None] = [None]
    watch_stop = threading.Event()
    watcher = threading.Thread(target=_watch_budget, args=(spec, current, counters, watch_stop),
                               name=f"{spec.name}-budget", daemon=True)
    watcher.start()

    def guarded(what: str, fn: Callable[[], Iterable[Message] | None], msg: Any = None) -> None:
        t0 = time.perf_counter()
        current[0] = _Busy(what, lambda: summarise(msg) if msg is not None else "(none)")
        try:
            publish_all(fn())
        except InputRejected as exc:
            key = type(msg).key(bus.robot_id) if isinstance(msg, Message) else what
            on_reject(key, exc)
        except ServiceFailure as exc:
            counters.failure = f"{spec.name}: {exc}"
            log.error("%s; the service stops", counters.failure)
        except Exception:
            counters.handler_errors += 1
            log.exception("%s: %s failed; the service goes on", spec.name, what)
        finally:
            current[0] = None
        counters.latencies_ms.append((time.perf_counter() - t0) * 1000.0)

    on_start = getattr(handler, "on_start", None)
    if on_start is not None:
        guarded("on_start", on_start)
    if ready is not None:
        ready()
    on_idle = getattr(handler, "on_idle", None)
    next_health = 0.0
    next_idle = time.monotonic() + spec.idle_period_s
    def publish_health() -> None:
        bus.publish(counters.health(spec, inbox_depth=inbox.queue.qsize(), connected=bus.is_connected()),
                    service=spec.name)

    try:
        while not stop.is_set() and not counters.failure:
            now = time.monotonic()
            if now >= next_health:
                publish_health()
                heart.beat()
                next_health = now + health_period_s
            if on_idle is not None and now >= next_idle:
                guarded("on_idle", lambda now=now: on_idle(now))
                next_idle = now + spec.idle_period_s
            for cls, (event, sent_s) in list(last_events.items()):
                if now - sent_s >= spec.republish_period_s:
                    bus.publish(event)
                    last_events[cls] = (event, now)
            timeout = max(0.0, min(next_health, next_idle if on_idle else next_health) - time.monotonic())
            try:
                kind, item = inbox.queue.get(timeout=min(timeout, 0.1))
            except queue.Empty:
                continue
            counters.handled += 1
            if kind == "msg":
                guarded(f"handle({type(item).__name__})", lambda item=item: handler.handle(item), item)
            elif kind == "latest":
                msg = inbox.take_latest(item)
                guarded(f"handle({item.__name__})", lambda msg=msg: handler.handle(msg), msg)
            elif kind == "query":
                current[0] = _Busy(f"serve({type(item.request).__name__})", lambda item=item: summarise(item.request))
                try:
                    _answer(spec.name, serve, item, counters)
                finally:
                    current[0] = None
            elif kind == "alive" and on_alive is not None:
                guarded("on_alive", lambda item=item: on_alive(*item))
        if counters.failure:
            publish_health()
            heart.fail(counters.failure)
    finally:
        watch_stop.set()
        on_stop = getattr(handler, "on_stop", None)
        if on_stop is not None:
            guarded("on_stop", on_stop)
        token.undeclare()
        for d in declared:
            d.undeclare()
        log.info("%s: stopped after %d messages", spec.name, counters.handled)
    return counters


def _answer(name: str, serve: Any, item: _QueryItem, counters: Counters) -> None:
    try:
        reply = serve(item.request)
    except CogmapError as exc:  # a request the service cannot answer now: the asker is told why
        log.debug("%s: serve(%s): %s", name, type(item.request).__name__, exc)
        item.responder.reply_error(f"{type(exc).__name__}: {exc}")
        return
    except Exception as exc:
        counters.handler_errors += 1
        log.exception("%s: serve(%s) failed", name, type(item.request).__name__)
        item.responder.reply_error(f"{type(exc).__name__}: {exc}")
        return
    item.responder.reply(reply)


def run_lanes(bus: Bus, spec: ServiceSpec, handler: Handler, lanes: Sequence[Lane],
              lane_bus: Callable[[str], Bus], *, stop: threading.Event | None = None) -> Counters:
    """Run ``handler`` on ``bus`` and every lane on its robot's bus, each loop in its own thread.

    Args:
        bus: The first robot's bus.
        spec: The first robot's spec.
        handler: The first robot's handler.
        lanes: The other robots.
        lane_bus: A bus of the given robot id over the same session.
        stop: Ends every loop; a new one bound to SIGTERM/SIGINT if None.

    Returns:
        The first robot's counters, or the counters of the first lane that failed (``failure`` set).
    """
    if stop is None:
        stop = threading.Event()
        install_stop_signals(stop)
    results: dict[str, Counters] = {}

    def run_lane(lane: Lane) -> None:
        try:
            results[lane.robot_id] = run_service(lane_bus(lane.robot_id), lane.spec, lane.handler, stop=stop)
        finally:
            stop.set()  # one robot's loop ended (a failure): the process stops, the supervisor decides

    threads = [threading.Thread(target=run_lane, args=(lane,), name=f"{spec.name}-{lane.robot_id}", daemon=True)
               for lane in lanes]
    for thread in threads:
        thread.start()
    try:
        counters = run_service(bus, spec, handler, stop=stop)
    finally:
        stop.set()
        for thread in threads:
            thread.join(10.0)
    failed = [c for c in results.values() if c.failure]
    return counters if counters.failure or not failed else failed[0]
