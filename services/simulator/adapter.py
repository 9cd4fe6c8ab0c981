"""Bus adapter of the simulator: the lockstep tick protocol, the realtime clock, the camera queryable.

Lockstep (default, ``ARCHITECTURE.md``): the simulator publishes ``LaserScan``, ``Odometry`` and
``TruthState`` for tick ``k``; a ``Twist`` with ``tick == k`` steps one control tick and publishes
tick ``k + 1``; a ``Twist`` for any other tick is ignored; while nobody drives, tick ``k`` is
re-published once per ``republish_period_s`` for late joiners. Realtime: ``on_idle`` steps on the
wall clock (``tick_s / speed_factor``) with the latest ``Twist``, zero after ``command_timeout_s`` of
silence. ``SimCommand`` teleports (tick unchanged, tick ``k`` re-published). A ``MoveResult`` that
reached its goal marks where an intervention (``config.interventions``) carries the robot back to.
No domain logic here.

A fleet (``config.fleet``: several robots in one world, ``services.simulator.fleet``) runs one
``FleetLane`` per robot, each on its robot's bus (``runtime.service.run_lanes``): the lane takes its
robot's ``Twist``, ``SimCommand`` and ``MoveResult``, serves its cameras, and publishes its tick; the
lane whose command completes a tick publishes every robot's next tick. A lane also hears its robot's
``Decision`` and ``Mission``: a decision that says done, or a STOP mission, parks the robot (it no
longer holds the shared clock); a new explore or reach mission un-parks it. A STOP that comes while
the latest decision's move is under way parks the robot when that move's ``MoveResult`` comes (motion
follows a result with a zero command), so where the robot stops never depends on when the STOP
arrived. The lane hears the decision before the harness's STOP that answers it: both reach it
through the same router, the STOP one hop later. The first lane computes
the coverage ceilings. A fleet keeps no checkpoint (a fleet's run cannot be resumed yet).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from runtime.bus import Bus
from runtime.files import describe_os_error
from runtime.service import Lane, ServiceSpec
from schemas.base import Message
from schemas.errors import ServiceFailure
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus, Twist
from schemas.planner import Decision
from schemas.simulator import CameraFrames, CameraRequest, LaserScan, Odometry, SimCommand, TruthState
from services.simulator import checkpoint
from services.simulator.config import SimulatorConfig
from services.simulator.core import Simulator
from services.simulator.errors import CheckpointError, PoseError
from services.simulator.fleet import Fleet
from worlds.visibility import CeilingBuilder

log = logging.getLogger(__name__)

SPEC = ServiceSpec(
    name="simulator",
    subscribes=(Twist, SimCommand, MoveResult),
    publishes=(LaserScan, Odometry, TruthState),
    serves=((CameraRequest, CameraFrames),),
    latest_only=(Twist,),
    idle_period_s=0.1,
)
_MAX_CATCH_UP_TICKS = 5


class SimulatorAdapter:
    """The simulator's ``Handler``.

    Args:
        sim: The simulator core.
        config: The service configuration (clock mode, periods).
    """

    def __init__(self, sim: Simulator, config: SimulatorConfig):
        self.sim = sim
        self.config = config
        self.realtime = config.clock == "realtime"
        self._last_publish_s: float | None = None
        self._command = (0.0, 0.0)
        self._command_s: float | None = None
        self._next_step_s: float | None = None
        self._seen_commands: set[int] = set()
        self.ignored_twists = 0
        self.state_dir = Path(config.state_dir) if config.state_dir else None
        self.cache_dir = Path(config.ceiling_cache_dir) if config.ceiling_cache_dir else None
        self._ceiling: CeilingBuilder | None = None
        self._ceiling_key: str | None = None

    def prepare_ceiling(self) -> None:
        """Load the coverage ceiling from the checkpoint or the cache, else start computing it (``on_idle``)."""
        key = self.sim.ceiling_key()
        if not self.config.ceiling_enabled or key is None:
            return
        self._ceiling_key = key
        for directory in (self.state_dir, self.cache_dir):
            mask = checkpoint.load_ceiling(directory, key, self.sim.world.shape) if directory is not None else None
            if mask is not None:
                self.sim.set_ceiling(mask)
                self._keep_ceiling(mask)
                log.info("simulator: coverage ceiling %s loaded from %s", key, directory)
                return
        self._ceiling = self.sim.ceiling_builder()
        if self._ceiling is not None:
            log.info("simulator: computing the coverage ceiling from %d lattice points", len(self._ceiling.points))

    def _keep_ceiling(self, mask: np.ndarray) -> None:
        assert self._ceiling_key is not None
        for directory in (self.state_dir, self.cache_dir):
            if directory is not None and not checkpoint.ceiling_path(directory, self._ceiling_key).exists():
                try:
                    checkpoint.save_ceiling(directory, self._ceiling_key, mask)
                except OSError as exc:
                    log.error("simulator: could not keep the coverage ceiling in %s: %s", directory, exc)

    def _advance_ceiling(self) -> None:
        """Scan lattice points for ``ceiling_budget_ms``; report and keep the ceiling once complete."""
        builder = self._ceiling
        if builder is None:
            return
        deadline = time.perf_counter() + self.config.ceiling_budget_ms / 1000.0
        while not builder.advance(4) and time.perf_counter() < deadline:
            pass
        self._ceiling_done(builder)

    def finish_ceiling(self) -> None:
        """Compute what is left of the coverage ceiling now: a harness without idle time calls it before a run."""
        builder = self._ceiling
        if builder is None:
            return
        while not builder.advance(64):
            pass
        self._ceiling_done(builder)

    def _ceiling_done(self, builder: CeilingBuilder) -> None:
        if builder.done:
            mask = builder.mask()
            self.sim.set_ceiling(mask)
            self._keep_ceiling(mask)
            self._ceiling = None
            log.info("simulator: coverage ceiling %.4f of %.1f m² reachable", self.sim.truth_message().coverage_ceiling
                     or 0.0, self.sim.truth_message().reachable_area_m2)

    def _checkpoint(self, *, force: bool = False) -> None:
        if self.state_dir is None:
            return
        every = self.config.checkpoint_every_ticks
        if force or self.sim.tick % every == 0:
            try:
                checkpoint.save(self.sim.state(), self.state_dir,
                                with_coverage=force or self.sim.tick % (10 * every) == 0)
            except OSError as exc:
                raise ServiceFailure(describe_os_error(exc, f"cannot save the checkpoint of tick {self.sim.tick} "
                                                            f"to {self.state_dir}")) from exc

    def _publish_tick(self) -> list[Message]:
        self._last_publish_s = time.monotonic()
        return list(self.sim.tick_messages())

    def _tick_stream(self) -> Iterator[Message]:
        """A lockstep tick's messages one by one, then its checkpoint: motion gets the tick first.

        The runtime publishes each message as it comes, so motion already works on the scan and the
        odometry while the simulator adds the scan to the coverage (``Simulator.step(defer_coverage=
        True)``) and then writes the checkpoint (fsync'd every ``checkpoint_every_ticks``). Both used
        to come first: 0.5 ms of each tick's critical path, and 14 % of the simulator's wall time
        in the checkpoint. A crash before the checkpoint loses no more than one between two
        checkpoints does: the restarted simulator goes on from the last one.
        """
        self._last_publish_s = time.monotonic()
        yield self.sim.scan_message()
        yield self.sim.odometry_message()
        yield self.sim.truth_message()
        self._checkpoint()

    def on_stop(self) -> None:
        """Save the final checkpoint (a disk that refuses it was already reported: nothing more to do)."""
        try:
            self._checkpoint(force=True)
        except ServiceFailure as exc:
            log.error("simulator: %s", exc)

    def on_start(self) -> list[Message]:
        """Publish tick 0 (or the current tick)."""
        log.info("simulator: world %s, %s clock, start pose %s", self.sim.world.name, self.config.clock,
                 tuple(round(v, 3) for v in self.sim.true_pose))
        return self._publish_tick()

    def handle(self, msg: Message) -> Iterable[Message]:
        """Step on a matching ``Twist`` (lockstep) or keep it (realtime); teleport on ``SimCommand``.

        A lockstep step's messages come from ``_tick_stream``: the checkpoint is written once they
        have all been taken (published), as the runtime and the in-process bus do.
        """
        match msg:
            case Twist():
                if self.realtime:
                    self._command = (msg.v_mps, msg.w_radps)
                    self._command_s = time.monotonic()
                    return []
                if msg.tick != self.sim.tick:
                    self.ignored_twists += 1
                    log.debug("ignoring Twist for tick %d at tick %d", msg.tick, self.sim.tick)
                    return []
                self.sim.step(msg.v_mps, msg.w_radps, defer_coverage=True)
                return self._tick_stream()
            case MoveResult():
                if msg.status is MoveStatus.REACHED:
                    self.sim.mark_reached()  # motion publishes a result before its last Twist: still tick k
                return []
            case SimCommand():
                if msg.command_id in self._seen_commands:
                    return []
                self._seen_commands.add(msg.command_id)
                try:
                    self.sim.teleport(msg.true_x_m, msg.true_y_m, msg.true_yaw_rad, move_odometry=msg.move_odometry)
                except PoseError as exc:
                    log.warning("SimCommand %d refused: %s", msg.command_id, exc)
                    return []
                log.info("teleported to (%.2f, %.2f, %.2f) by command %d", msg.true_x_m, msg.true_y_m,
                         msg.true_yaw_rad, msg.command_id)
                self._checkpoint(force=True)
                return self._publish_tick()
        return []

    def serve(self, request: Message) -> Message:
        """Answer a ``CameraRequest`` with the current tick's ``CameraFrames``."""
        return self.sim.camera_frames()

    def on_idle(self, now_s: float) -> Iterable[Message]:
        """Realtime: step when due. Lockstep: re-publish the current tick once per period.

        Either way, a coverage ceiling still being computed advances by ``ceiling_budget_ms``.
        """
        self._advance_ceiling()
        if not self.realtime:
            if self._last_publish_s is None or now_s - self._last_publish_s >= self.config.republish_period_s:
                return self._publish_tick()
            return []
        period = self.config.tick_s / self.config.speed_factor
        if self._next_step_s is None:
            self._next_step_s = now_s + period
            return []
        out: list[Message] = []
        steps = 0
        while now_s >= self._next_step_s and steps < _MAX_CATCH_UP_TICKS:
            stale = self._command_s is None or now_s - self._command_s > self.config.command_timeout_s
            v, w = (0.0, 0.0) if stale else self._command
            self.sim.step(v, w)
            self._checkpoint()
            out.extend(self._publish_tick())
            self._next_step_s += period
            steps += 1
        if now_s >= self._next_step_s:
            log.warning("realtime clock %.3f s behind; skipping ahead", now_s - self._next_step_s)
            self._next_step_s = now_s + period
        return out


FLEET_SPEC = dataclasses.replace(SPEC, subscribes=(Twist, SimCommand, MoveResult, Decision, Mission),
                                 latest_only=())


class FleetLane:
    """One robot of a fleet: its commands, its camera queryable, its tick messages.

    Args:
        fleet: The shared fleet core.
        robot_id: This lane's robot.
        config: The service configuration.
        lock: Guards ``fleet`` (every lane runs in its own thread).
        buses: Every robot's bus, to publish the others' ticks when this lane's command steps the world.
        lanes: Every robot's lane (the ceiling leader sets the ceilings of all).
    """

    def __init__(self, fleet: Fleet, robot_id: str, config: SimulatorConfig, *, lock: threading.Lock,
                 buses: dict[str, Bus], lanes: dict[str, FleetLane]):
        self.fleet = fleet
        self.robot_id = robot_id
        self.sim = fleet.sims[robot_id]
        self.config = config
        self.lock = lock
        self.buses = buses
        self.all_lanes = lanes
        self.last_publish_s: float | None = None
        self.ignored_twists = 0
        self._seen_commands: set[int] = set()
        self._missions: set[int] = set()
        self._moving_goal = -1  # the goal id of its latest decision's move until its result (-1: none)
        self._park_after_move = False
        self._ceilings: list[tuple[str, CeilingBuilder]] = []
        self.cache_dir = Path(config.ceiling_cache_dir) if config.ceiling_cache_dir else None

    def lanes(self) -> list[Lane]:
        """The other robots' lanes (``runtime.service.run_lanes``); only the first robot's lane has them."""
        if self.robot_id != self.fleet.ids[0]:
            return []
        return [Lane(rid, FLEET_SPEC, self.all_lanes[rid]) for rid in self.fleet.ids[1:]]

    def prepare_ceilings(self) -> None:
        """Load every robot's coverage ceiling from the cache, else queue it for ``on_idle`` (first lane)."""
        if not self.config.ceiling_enabled:
            return
        todo: dict[str, list[str]] = {}
        for rid, sim in self.fleet.sims.items():
            key = sim.ceiling_key()
            if key is not None:
                todo.setdefault(key, []).append(rid)
        for key, rids in todo.items():
            sim = self.fleet.sims[rids[0]]
            mask = checkpoint.load_ceiling(self.cache_dir, key, sim.world.shape) if self.cache_dir else None
            if mask is not None:
                for rid in rids:
                    self.fleet.sims[rid].set_ceiling(mask)
                continue
            builder = sim.ceiling_builder()
            if builder is not None:
                self._ceilings.append((key, builder))

    def _advance_ceilings(self) -> None:
        if not self._ceilings:
            return
        key, builder = self._ceilings[0]
        deadline = time.perf_counter() + self.config.ceiling_budget_ms / 1000.0
        while not builder.advance(4) and time.perf_counter() < deadline:
            pass
        if not builder.done:
            return
        mask = builder.mask()
        self._ceilings.pop(0)
        with self.lock:
            for sim in self.fleet.sims.values():
                if sim.ceiling_key() == key:
                    sim.set_ceiling(mask)
        if self.cache_dir is not None:
            try:
                checkpoint.save_ceiling(self.cache_dir, key, mask)
            except OSError as exc:
                log.error("simulator: could not keep the coverage ceiling in %s: %s", self.cache_dir, exc)

    def _own_tick(self) -> list[Message]:
        self.last_publish_s = time.monotonic()
        return list(self.sim.tick_messages())

    def _stepped(self) -> list[Message]:
        """The world stepped: publish every other robot's new tick, return this robot's."""
        for rid, lane in self.all_lanes.items():
            if rid != self.robot_id:
                lane.last_publish_s = time.monotonic()
                for msg in lane.sim.tick_messages():
                    self.buses[rid].publish(msg)
        return self._own_tick()

    def on_start(self) -> list[Message]:
        """Publish tick 0 of this robot."""
        log.info("simulator: robot %s of %d in %s, start pose %s", self.robot_id, len(self.fleet.ids),
                 self.sim.world.name, tuple(round(v, 3) for v in self.sim.true_pose))
        with self.lock:
            return self._own_tick()

    def handle(self, msg: Message) -> Iterable[Message]:
        """A command steps the world when it completes the tick; done decisions and missions park and un-park."""
        with self.lock:
            match msg:
                case Twist():
                    if self.fleet.submit(self.robot_id, msg.tick, msg.v_mps, msg.w_radps):
                        return self._stepped()
                    if msg.tick != self.fleet.tick:
                        self.ignored_twists += 1
                    return []
                case Decision():
                    if msg.goal_id >= 0 and not msg.done:
                        self._moving_goal = max(self._moving_goal, msg.goal_id)
                    return self._park() if msg.done else []
                case Mission():
                    if msg.mission_id in self._missions:
                        return []
                    self._missions.add(msg.mission_id)
                    if msg.kind is not MissionKind.STOP:
                        self._park_after_move = False
                        self.fleet.unpark(self.robot_id)
                    elif self._moving_goal >= 0:
                        self._park_after_move = True  # parked when the move ends: at a tick fixed by the run
                    else:
                        return self._park()
                    return []
                case MoveResult():
                    if msg.status is MoveStatus.REACHED:
                        self.sim.mark_reached()
                    if 0 <= self._moving_goal <= msg.goal_id:
                        self._moving_goal = -1
                        if self._park_after_move:
                            self._park_after_move = False
                            return self._park()  # its last command, after the result, is a stop
                    return []
                case SimCommand():
                    if msg.command_id in self._seen_commands:
                        return []
                    self._seen_commands.add(msg.command_id)
                    try:
                        self.fleet.teleport(self.robot_id, msg.true_x_m, msg.true_y_m, msg.true_yaw_rad,
                                            move_odometry=msg.move_odometry)
                    except PoseError as exc:
                        log.warning("SimCommand %d refused: %s", msg.command_id, exc)
                        return []
                    return self._stepped()
        return []

    def _park(self) -> list[Message]:
        """Park this robot; if that completes the tick the others wait on, the world steps (its messages)."""
        return self._stepped() if self.fleet.park(self.robot_id) else []

    def serve(self, request: Message) -> Message:
        """This robot's ``CameraFrames`` (the other robots in view)."""
        with self.lock:
            return self.fleet.camera_frames(self.robot_id)

    def on_idle(self, now_s: float) -> Iterable[Message]:
        """Re-publish this robot's tick once per period; the first lane advances the ceilings."""
        self._advance_ceilings()
        if self.last_publish_s is None or now_s - self.last_publish_s >= self.config.republish_period_s:
            with self.lock:
                return self._own_tick()
        return []


def build_fleet(config: SimulatorConfig, bus: Bus) -> tuple[ServiceSpec, FleetLane]:
    """The first robot's spec and lane of a fleet; its ``lanes()`` are the others'."""
    fleet = Fleet.from_config(config)
    if config.clock == "realtime":
        raise ServiceFailure("a fleet runs in lockstep only")
    if config.state_dir is not None:
        log.info("simulator: a fleet keeps no checkpoint (state_dir %s unused)", config.state_dir)
    lock = threading.Lock()
    for_robot = getattr(bus, "for_robot", None)
    buses = {rid: (for_robot(rid) if for_robot is not None else bus) for rid in fleet.ids}
    lanes: dict[str, FleetLane] = {}
    for rid in fleet.ids:
        lanes[rid] = FleetLane(fleet, rid, config, lock=lock, buses=buses, lanes=lanes)
    first = lanes[fleet.ids[0]]
    first.prepare_ceilings()
    return FLEET_SPEC, first


def build(config: SimulatorConfig, bus: Bus) -> tuple[ServiceSpec, SimulatorAdapter | FleetLane]:
    """Make the service spec and adapter from the configuration (loads world and scenario files)."""
    if config.fleet:
        return build_fleet(config, bus)
    sim = Simulator.from_config(config)
    if config.state_dir is not None:
        try:
            saved = checkpoint.load(Path(config.state_dir))
        except CheckpointError as exc:
            raise ServiceFailure(f"{exc}; move it aside to start the world afresh") from exc
        if saved is not None:
            try:
                sim.restore(saved)
                log.info("simulator: resumed at tick %d, pose %s", sim.tick, tuple(round(v, 3) for v in sim.true_pose))
            except (PoseError, KeyError, TypeError, ValueError) as exc:
                log.error("simulator: checkpoint does not fit this world (%s): starting afresh", exc)
    adapter = SimulatorAdapter(sim, config)
    adapter.prepare_ceiling()
    spec = SPEC
    if config.clock == "realtime":
        spec = dataclasses.replace(SPEC, idle_period_s=min(0.1, config.tick_s / config.speed_factor / 4.0))
    return spec, adapter
