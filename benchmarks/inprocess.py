"""The whole loop in one process, message by message: deterministic runs for tuning and for tests.

The five services' own handlers (``services/<name>/adapter.py`` ``build``: the code the processes
run) are wired to an in-process bus that delivers every published message, in order, to the
handlers that subscribe to its schema, and answers queries by calling the serving handler at once.
Each message goes through the codec as on the wire. Nothing depends on the wall clock, the load of
the machine or thread scheduling, so the same world, start, seed and parameters give the same run
every time; a zenoh run (``cogmap explore``) is what is measured for real, this is how the agent is
tuned over many worlds quickly (``cogmap bench inprocess``).

What is left out: the router, liveliness and restarts (no process dies here), the harness's
interventions and kicks (a run that stalls ends as ``stalled``), the supervisor.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict, deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from evaluation.explore import add_run_args, build_compose, run_limits, run_parameters
from evaluation.harness import Limits
from evaluation.preflight import world_of
from evaluation.report import RunRecord, belief_sample, compute_metrics, decision_sample, truth_sample, write_report
from runtime.bus import Closeable, OnAlive, OnMessage, OnQuery, OnRaw, OnReject, Responder
from runtime.service import ServiceSpec
from runtime.settings import build_config, parse_value, set_dotted
from schemas.base import Message
from schemas.belief import BeliefState, GridRequest, MapSnapshot, MapSnapshotRequest, OccupancyGrid
from schemas.codec import decode, encode
from schemas.errors import CogmapError, ConfigError
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from schemas.planner import Decision
from schemas.simulator import TruthState
from services.belief.adapter import build as build_belief
from services.belief.config import BeliefServiceConfig
from services.motion.adapter import build as build_motion
from services.motion.config import MotionConfig
from services.perception.adapter import build as build_perception
from services.perception.config import PerceptionConfig
from services.planner.adapter import build as build_planner
from services.planner.config import PlannerConfig
from services.simulator.adapter import build as build_simulator
from services.simulator.config import SimulatorConfig
from worlds.maps import World, load_world

M = TypeVar("M", bound=Message)
SERVICES: dict[str, tuple[type[Any], Callable[..., tuple[ServiceSpec, Any]]]] = {
    "simulator": (SimulatorConfig, build_simulator),
    "perception": (PerceptionConfig, build_perception),
    "belief": (BeliefServiceConfig, build_belief),
    "planner": (PlannerConfig, build_planner),
    "motion": (MotionConfig, build_motion),
}
MAX_MESSAGES = 5_000_000
"""A run that needs more messages than this is stopped (a loop that never ends)."""


class _Handle:
    def undeclare(self) -> None:
        pass


class _Reply:
    def __init__(self) -> None:
        self.message: Message | None = None

    def reply(self, msg: Message) -> None:
        self.message = msg

    def reply_error(self, text: str) -> None:
        self.message = None


class InProcessBus:
    """A ``runtime.bus.Bus`` inside one process: FIFO delivery through the codec, queries answered at once."""

    def __init__(self, robot_id: str = "tb3") -> None:
        self.robot_id = robot_id
        self.queue: deque[Message] = deque()
        self.subscribers: dict[type[Message], list[OnMessage]] = defaultdict(list)
        self.servers: dict[type[Message], OnQuery] = {}
        self.alive: set[str] = set()
        self.delivered = 0

    def publish(self, msg: Message, *, service: str | None = None) -> None:
        """Queue ``msg`` (encoded and decoded, as on the wire)."""
        payload, encoding = encode(msg)
        self.queue.append(decode(payload, encoding, type(msg)))

    def publish_raw(self, key: str, payload: bytes, encoding: str) -> None:
        """Raw publishing has no subscriber here."""

    def subscribe(self, cls: type[Message], on_message: OnMessage, on_reject: OnReject, *,
                  service: str | None = None) -> Closeable:
        """Deliver every ``cls`` message to ``on_message``."""
        self.subscribers[cls].append(on_message)
        return _Handle()

    def subscribe_raw(self, key_expr: str, on_sample: OnRaw) -> Closeable:
        """Raw subscriptions hear nothing here."""
        return _Handle()

    def serve(self, cls: type[Message], on_query: OnQuery, on_reject: OnReject) -> Closeable:
        """Answer queries whose payload is a ``cls`` message."""
        self.servers[cls] = on_query
        return _Handle()

    def query(self, request: Message, reply_cls: type[M], *, timeout_s: float) -> M | None:
        """The serving handler's reply, at once (None without one or on an error reply)."""
        server = self.servers.get(type(request))
        if server is None:
            return None
        reply = _Reply()
        server(request, reply)
        return reply.message if isinstance(reply.message, reply_cls) else None

    def declare_alive(self, service: str) -> Closeable:
        """Services are alive for the whole run."""
        self.alive.add(service)
        return _Handle()

    def watch_alive(self, on_alive: OnAlive) -> Closeable:
        """Report the services alive now; nothing changes afterwards."""
        for name in sorted(self.alive):
            on_alive(name, True)
        return _Handle()

    def alive_services(self) -> set[str]:
        """The services of the run."""
        return set(self.alive)

    def is_connected(self) -> bool:
        """Always."""
        return True

    def step(self) -> bool:
        """Deliver the next queued message to its subscribers; False when the queue is empty."""
        if not self.queue:
            return False
        msg = self.queue.popleft()
        self.delivered += 1
        for on_message in list(self.subscribers.get(type(msg), ())):
            on_message(msg)
        return True


def _answer(handler: Any) -> OnQuery:
    def on_query(request: Message, responder: Responder) -> None:
        try:
            responder.reply(handler.serve(request))
        except CogmapError as exc:
            responder.reply_error(str(exc))
    return on_query


def _wire(bus: InProcessBus, spec: ServiceSpec, handler: Any) -> None:
    def deliver(msg: Message) -> None:
        for out in handler.handle(msg) or ():
            bus.publish(out)

    for cls in spec.subscribes:
        bus.subscribe(cls, deliver, lambda key, exc: None)
    for request, _reply in spec.serves:
        bus.serve(request, _answer(handler), lambda key, exc: None)
    bus.declare_alive(spec.name)


class Recorder:
    """What the harness keeps of a run, from the messages on the bus (the same samples as ``RunRecord``)."""

    def __init__(self, bus: InProcessBus, record: RunRecord, limits: Limits) -> None:
        self.record = record
        self.limits = limits
        self.truth: TruthState | None = None
        self.done_reason = ""
        self._seen: set[tuple[str, int]] = set()
        for cls in (TruthState, BeliefState, Decision, MoveResult, Observation):
            bus.subscribe(cls, self.on_message, lambda key, exc: None)

    def _new(self, kind: str, ident: int) -> bool:
        if (kind, ident) in self._seen:
            return False
        self._seen.add((kind, ident))
        return True

    def on_message(self, msg: Message) -> None:
        """Record one message; set ``done_reason`` when the run ends."""
        t = self.truth
        match msg:
            case TruthState():
                if t is None or msg.tick > t.tick or msg.distance_m != t.distance_m or \
                        msg.coverage_ceiling != t.coverage_ceiling:
                    self.truth = msg
                    self.record.truth.append(truth_sample(msg))
                    self.record.reachable_area_m2 = msg.reachable_area_m2
                    if msg.distance_m >= self.limits.max_distance_m:
                        self.done_reason = "max_distance_m"
            case BeliefState() if self._new("belief", msg.step):
                self.record.places, self.record.views = msg.place_count, msg.view_count
                sample = belief_sample(msg, self.record.truth)
                if sample is not None:
                    self.record.beliefs.append(sample)
            case Decision() if self._new("decision", msg.step):
                self.record.steps += 1
                self.record.decision_ms.append(msg.latency_ms)
                self.record.decisions.append(decision_sample(msg, t))
                if msg.done:
                    self.done_reason = "complete"
                elif self.record.steps >= self.limits.max_steps:
                    self.done_reason = "max_steps"
            case Observation() if t is not None and self._new("observation", msg.step):
                self.record.observation_points.append((t.true_x_m, t.true_y_m))
            case MoveResult() if msg.status == MoveStatus.REACHED:
                pass


def service_configs(args: argparse.Namespace) -> dict[str, Any]:
    """Each service's configuration for one run: the compose file's parameters, then ``--set``.

    Raises:
        ConfigError: a bad parameter or ``--set``.
    """
    compose = build_compose(args, Path("/nonexistent-inprocess"), name="inprocess")
    overrides: dict[str, dict[str, Any]] = defaultdict(dict)
    for item in args.set:
        key, sep, value = item.partition("=")
        service, dot, rest = key.partition(".")
        if not sep or not dot or service not in SERVICES:
            raise ConfigError(f"--set expects SERVICE.KEY=VALUE with SERVICE one of {sorted(SERVICES)}, got {item!r}")
        set_dotted(overrides[service], rest, parse_value(value))
    out = {}
    for name, (cls, _build) in SERVICES.items():
        params = compose.params_of(name)
        for key in ("state_dir", "checkpoint_dir"):
            params.pop(key, None)
        out[name] = build_config(cls, [params, overrides.get(name, {})], what=name)
    return out


def run_inprocess(args: argparse.Namespace, *, mission: MissionKind = MissionKind.EXPLORE,
                  **fields: Any) -> tuple[RunRecord, World]:
    """One run of the whole loop in this process (see the module docstring); its record and world."""
    bus = InProcessBus()
    configs = service_configs(args)
    limits = run_limits(args)
    world = load_world(world_of(build_compose(args, Path("/nonexistent-inprocess"), name="inprocess")))
    record = RunRecord(world=world.name, parameters={**run_parameters(
        args, start_index=args.start_index, start=list(args.start) if args.start else None,
        scenario=str(args.scenario.resolve()) if args.scenario else None), "inprocess": True})
    recorder = Recorder(bus, record, limits)
    handlers = {}
    for name, (_cls, build) in SERVICES.items():
        spec, handler = build(configs[name], bus)
        _wire(bus, spec, handler)
        handlers[name] = handler
    handlers["simulator"].finish_ceiling()
    for name in SERVICES:
        start = getattr(handlers[name], "on_start", None)
        for out in (start() if start is not None else None) or ():
            bus.publish(out)
    while recorder.truth is None and bus.step():
        pass
    if recorder.truth is not None:
        t = recorder.truth
        record.start_pose = (t.true_x_m, t.true_y_m, t.true_yaw_rad)
    bus.publish(Mission(mission_id=1, kind=mission, **fields))
    t0 = time.monotonic()
    while not recorder.done_reason:
        if not bus.step():
            recorder.done_reason = "stalled"
        elif bus.delivered > MAX_MESSAGES:
            recorder.done_reason = "max_messages"
        elif time.monotonic() - t0 > limits.max_wall_s:
            recorder.done_reason = "max_wall_s"
    record.wall_s = time.monotonic() - t0
    record.finished = recorder.done_reason
    record.snapshot = bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=0.0)
    record.grid = bus.query(GridRequest(), OccupancyGrid, timeout_s=0.0)
    if record.snapshot is not None:
        record.places = len(record.snapshot.places)
    return record, world


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap bench inprocess``: one deterministic in-process exploration; prints its metrics as JSON."""
    parser = argparse.ArgumentParser(prog="cogmap bench inprocess", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.add_argument("--out", type=Path, help="also write the report folder here")
    parser.add_argument("--json", action="store_true", help="print metrics.json (the default output)")
    args = parser.parse_args(argv)
    try:
        record, world = run_inprocess(args)
    except CogmapError as exc:
        sys.stderr.write(f"cogmap bench inprocess: error: {exc}\n")
        return 2
    metrics = write_report(args.out, record, world) if args.out else compute_metrics(record, world)
    sys.stdout.write(json.dumps(metrics, indent=1, default=lambda v: None if isinstance(v, float) and
                                math.isnan(v) else str(v)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
