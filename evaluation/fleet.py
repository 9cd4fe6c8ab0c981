"""``cogmap explore --robots K``: several robots explore one world together.

One simulator hosts every robot (``services/simulator/fleet.py``); each robot ``r0``, ``r1``, ... has its
own perception, belief, planner and motion under ``cogmap/<robot_id>/...`` (compose entries
``perception_r1``...). The robots start at distinct known poses of the world's starts (``--start-index``
is the first robot's; the next robots take the next starts), given to each planner in the team's
common frame (the world frame: ``team.origin``). The planners coordinate through the bus only
(``planner.Intent``, ``services/planner/team.py``).

The evaluator follows every robot with its own ``Harness`` (one per robot id, on one session) and
the team's coverage from the truth. A robot that ends (its planner says done, or one of its limits)
gets a STOP mission, which parks it in the simulator's shared clock; the run ends when every robot
has ended, or at the wall limit. The report (``evaluation.fleet_report``): each robot's own in
``OUT/<robot_id>/``, the team's in ``OUT``.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from evaluation.fleet_report import TeamSample, write_team_report
from evaluation.harness import Harness, Limits, service_costs
from evaluation.preflight import check_limits, check_services, check_writable, world_of
from evaluation.report import RunRecord
from runtime.bus import ZenohBus
from runtime.compose import Compose, ServiceEntry
from runtime.files import describe_os_error
from schemas.belief import GridRequest, MapSnapshot, MapSnapshotRequest, OccupancyGrid
from schemas.errors import ConfigError
from schemas.mission import MissionKind
from schemas.rig import rig_named
from schemas.robot import RobotBody
from worlds.maps import World, load_world

log = logging.getLogger(__name__)
ROBOT_SERVICES = ("perception", "belief", "planner", "motion")
MAX_ROBOTS = 8


def robot_ids(count: int) -> list[str]:
    """The fleet's robot ids: ``r0``, ``r1``, ..."""
    return [f"r{i}" for i in range(count)]


def parse_rigs(text: str | None, count: int, default: RobotBody) -> list[RobotBody]:
    """``--rigs tb3,forward,...``: one rig per robot (None: every robot has the composition's).

    Raises:
        ConfigError: a name is unknown, or the count is not the robots'.
    """
    if text is None:
        return [default] * count
    names = [n.strip() for n in text.split(",") if n.strip()]
    if len(names) != count:
        raise ConfigError(f"--rigs names {len(names)} rig{'s' if len(names) != 1 else ''} for {count} robots: "
                          "give one per robot, e.g. --rigs " + ",".join(["tb3"] * count))
    bodies = []
    for name in names:
        try:
            bodies.append(default.model_copy(update={"rig": rig_named(name)}))
        except ValueError as exc:
            raise ConfigError(f"--rigs: {exc}") from exc
    return bodies


def fleet_starts(world: World, count: int, first_index: int) -> list[tuple[float, float, float]]:
    """``count`` distinct starts of the world's, from ``first_index`` on (wrapping round).

    Raises:
        ConfigError: the world has fewer starts than robots.
    """
    starts = world.starts
    if count > len(starts):
        raise ConfigError(f"--robots {count}: {world.name} has {len(starts)} start pose"
                          f"{'s' if len(starts) != 1 else ''}, one robot each (at most {len(starts)} robots)")
    if not 0 <= first_index < len(starts):
        raise ConfigError(f"--start-index {first_index}: {world.name} has {len(starts)} start poses "
                          f"(0 to {len(starts) - 1})")
    return [tuple(float(v) for v in starts[(first_index + i) % len(starts)]) for i in range(count)]  # type: ignore[misc]


def build_fleet_compose(single: Compose, *, count: int, starts: list[tuple[float, float, float]],
                        bodies: list[RobotBody], out: Path) -> Compose:
    """The composition of a fleet from one robot's (``evaluation.explore.build_compose``).

    One simulator (robot ``r0``'s entry, hosting every robot) and ``perception_rK``, ``belief_rK``,
    ``planner_rK``, ``motion_rK`` per robot, each with its robot id, body, state folders and (the
    planner) the team section with its start in the common frame.
    """
    ids = robot_ids(count)
    services: dict[str, ServiceEntry] = {}
    sim = single.services["simulator"].model_copy(deep=True)
    sim.params.pop("state_dir", None)
    sim.params.pop("start", None)
    sim.params["fleet"] = [{"robot_id": rid, "start": list(start), "body": body.model_dump()}
                           for rid, start, body in zip(ids, starts, bodies, strict=True)]
    sim.robot_id = ids[0]
    services["simulator"] = sim
    for rid, start, body in zip(ids, starts, bodies, strict=True):
        state = out / "state" / rid
        for kind in ROBOT_SERVICES:
            entry = single.services[kind].model_copy(deep=True)
            entry.module = entry.module or f"services.{kind}"
            entry.robot_id = rid
            entry.params["body"] = body.model_dump()
            if kind == "perception":
                entry.params["state_dir"] = str((state / "perception").resolve())
            elif kind == "belief":
                entry.params["checkpoint_dir"] = str((state / "belief").resolve())
            elif kind == "planner":
                entry.params["state_dir"] = str((state / "planner").resolve())
                entry.params["team"] = {"enabled": True, "origin": list(start)}
            services[f"{kind}_{rid}"] = entry
    return single.model_copy(update={"services": services, "robot_id": ids[0]})


def fleet_service_sets(extra_args: dict[str, list[str]], count: int) -> dict[str, list[str]]:
    """``--set planner.KEY=V`` given to every robot's planner (``planner_r0``, ...); ``simulator`` as is."""
    out: dict[str, list[str]] = {}
    for name, items in extra_args.items():
        if name in ROBOT_SERVICES:
            for rid in robot_ids(count):
                out.setdefault(f"{name}_{rid}", []).extend(items)
        else:
            out.setdefault(name, []).extend(items)
    return out


def check_fleet(args: argparse.Namespace, single: Compose) -> None:
    """What a fleet run refuses, by the flags alone.

    Raises:
        ConfigError: a robot count out of range, or a flag that is one robot's only.
    """
    count = args.robots
    if not 1 <= count <= MAX_ROBOTS:
        raise ConfigError(f"--robots must be between 1 and {MAX_ROBOTS}, got {count}")
    for flag, given in (("--start", args.start is not None), ("--scenario", args.scenario is not None),
                        ("--resume", getattr(args, "resume", None) is not None),
                        ("--return-home", bool(getattr(args, "return_home", False))),
                        ("--record", bool(getattr(args, "record", False))),
                        ("--view", getattr(args, "view_port", None) is not None)):
        if given:
            raise ConfigError(f"{flag} is for one robot: a fleet (--robots {count}) starts at the world's starts "
                              "and cannot yet be resumed, recorded or viewed")
    if args.planner != "aif":
        raise ConfigError(f"--planner {args.planner}: a fleet's planners coordinate by the aif planner's rule; "
                          "use --planner aif")
    if single.security.enabled:
        raise ConfigError("a fleet runs with --compose sim (the secure profile's fleet keys are tested on their "
                          "own, tests/integration/test_fleet_security.py)")


class FleetHarness:
    """Follows every robot of a fleet (one ``Harness`` each) and the team's coverage.

    Args:
        buses: Each robot's bus (one session).
        records: Each robot's record.
        limits: Each robot's limits (``max_wall_s`` is the team's).
        progress: Called with a status now and then.
        check_failed: The supervisor's failure line, if a service failed.
    """

    def __init__(self, buses: dict[str, ZenohBus], records: dict[str, RunRecord], *, limits: Limits,
                 progress: Callable[[dict[str, Any]], None] | None = None,
                 check_failed: Callable[[], str | None] | None = None):
        self.harnesses = {rid: Harness(bus, records[rid], limits=limits) for rid, bus in buses.items()}
        self.limits = limits
        self.progress = progress
        self.check_failed = check_failed
        self.team: list[TeamSample] = []
        self.failure = ""
        self._stopped: set[str] = set()

    def _sample_team(self) -> None:
        first = next(iter(self.harnesses.values())).truth
        if first is None or first.team_coverage_fraction is None:
            return
        if self.team and first.tick <= self.team[-1].tick and first.coverage_ceiling == self.team[-1].coverage_ceiling:
            return
        self.team.append(TeamSample(first.tick, first.sim_time_s, first.team_coverage_fraction,
                                    first.team_covered_m2 or 0.0, first.overlap_m2 or 0.0, first.coverage_ceiling))

    def run(self) -> None:
        """Send every robot its mission, follow them until every one has ended, stop them, collect their maps."""
        t0 = time.monotonic()
        deadline = t0 + 10.0
        while any(h.truth is None for h in self.harnesses.values()) and time.monotonic() < deadline:
            for h in self.harnesses.values():
                h._drain(0.02)
        for h in self.harnesses.values():
            if h.truth is not None:
                h.record.start_pose = (h.truth.true_x_m, h.truth.true_y_m, h.truth.true_yaw_rad)
            h.send_mission(MissionKind.EXPLORE)
        last_activity = time.monotonic()
        next_progress = 0.0
        while True:
            active = False
            for rid, h in self.harnesses.items():
                if h._drain(0.01) or h._ticked:
                    active = True
                    h._ticked = False
                if h.done_reason and rid not in self._stopped:
                    self._stopped.add(rid)
                    h.record.finished = h.done_reason
                    h.record.wall_s = time.monotonic() - t0
                    log.info("robot %s ended: %s", rid, h.done_reason)
                    h.send_mission(MissionKind.STOP)  # parks it: the others no longer wait for it
                if h.record.failure and not self.failure:
                    self.failure = h.record.failure
            self._sample_team()
            now = time.monotonic()
            if active:
                last_activity = now
            elif now - last_activity > self.limits.kick_after_s:
                log.warning("no activity for %.0f s: re-sending the missions", self.limits.kick_after_s)
                for rid, h in self.harnesses.items():
                    if rid not in self._stopped:
                        h.record.kicks += 1
                        h.resend_mission()
                last_activity = now
            failed = self.check_failed() if self.check_failed is not None else None
            if failed and not self.failure:
                self.failure = failed
            if self.failure or len(self._stopped) == len(self.harnesses):
                break
            if now - t0 > self.limits.max_wall_s:
                for rid, h in self.harnesses.items():
                    if rid not in self._stopped:
                        h.record.finished = "max_wall_s"
                        h.record.wall_s = now - t0
                break
            if self.progress is not None and now >= next_progress:
                self.progress(self.status(now - t0))
                next_progress = now + 0.5
        if not self.failure:
            self._settle()
        if self.progress is not None:
            self.progress(self.status(time.monotonic() - t0))
        self._finish()

    def _settle(self, *, timeout_s: float = 20.0, quiet_s: float = 1.0) -> None:
        """Let the last moves end: a robot ended by a limit parks when its move does, and the world stops.

        Returns once no robot's tick has advanced for ``quiet_s`` (every robot parked: simulated time
        stands still), or after ``timeout_s``; the records then end at the same tick in every run.
        """
        deadline = time.monotonic() + timeout_s
        quiet_since = time.monotonic()
        last = -1
        while time.monotonic() < deadline:
            for h in self.harnesses.values():
                h._drain(0.02)
            self._sample_team()
            tick = max((h.truth.tick for h in self.harnesses.values() if h.truth is not None), default=-1)
            if tick != last:
                last, quiet_since = tick, time.monotonic()
            elif time.monotonic() - quiet_since >= quiet_s:
                return
        log.warning("the robots' last moves did not end within %.0f s; going on", timeout_s)

    def _finish(self) -> None:
        for h in self.harnesses.values():
            h.send_mission(MissionKind.STOP)
            h.record.failure = h.record.failure or self.failure
        if self.failure:
            return
        for h in self.harnesses.values():
            h._drain(0.05)
            record = h.record
            record.snapshot = h.bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=5.0)
            if record.snapshot is not None:
                record.places = len(record.snapshot.places)
            record.grid = h.bus.query(GridRequest(), OccupancyGrid, timeout_s=5.0)
            record.rejected_messages = sum(x.rejected_total for x in h.health.values())
            record.service_handle_ms = {name: service_costs(x) for name, x in sorted(h.health.items())}
        self._sample_team()

    def collisions(self) -> dict[str, int]:
        """Each robot's collisions with other robots (the simulator's count)."""
        return {rid: (h.truth.robot_collisions if h.truth is not None else 0) for rid, h in self.harnesses.items()}

    def status(self, wall_s: float) -> dict[str, Any]:
        """What the progress bar shows: the team's coverage, the robots' summed distance and steps."""
        team = self.team[-1] if self.team else None
        steps = sum(h.record.steps for h in self.harnesses.values())
        return {"phase": "explore", "coverage": team.coverage_fraction if team else 0.0,
                "distance_m": sum(h.truth.distance_m for h in self.harnesses.values() if h.truth is not None),
                "steps": steps, "places": sum(h.record.places for h in self.harnesses.values()),
                "decisions_per_s": steps / wall_s if wall_s > 0 else 0.0,
                "interventions": sum(h.record.interventions for h in self.harnesses.values()), "wall_s": wall_s}

    def close(self) -> None:
        """Undeclare every harness's subscriptions."""
        for h in self.harnesses.values():
            h.close()


def run_fleet(args: argparse.Namespace, out: Path, *, show_progress: bool) -> dict[str, Any]:
    """Run one fleet exploration into ``out`` and return the team's metrics.

    Raises:
        ConfigError: a flag the fleet refuses, a bad robot count, rig list or start (before any process starts).
        RunFailed: a service stopped on a fatal error.
    """
    from evaluation.explore import (  # the one-robot run it extends
        RunFailed,
        build_compose,
        composition,
        run_limits,
        run_parameters,
    )
    from evaluation.progress import ProgressDisplay
    from runtime.supervisor import parse_service_sets

    single = build_compose(args, out, name=f"fleet-{os.getpid()}")
    check_fleet(args, single)
    check_limits(args)
    count = args.robots
    world = load_world(world_of(single))
    bodies = parse_rigs(getattr(args, "rigs", None), count, single.robot or RobotBody())
    starts = fleet_starts(world, count, args.start_index)
    compose = build_fleet_compose(single, count=count, starts=starts, bodies=bodies, out=out)
    extra_args = fleet_service_sets(parse_service_sets(args.set), count)
    check_services(compose, extra_args)
    check_writable(out, flag="--out")
    for stale in (out / "state").glob("*/*/*") if (out / "state").exists() else []:
        if stale.is_file():
            stale.unlink()
    ids = robot_ids(count)
    records = {rid: RunRecord(world=world.name, parameters={"robot_id": rid, **run_parameters(
        args, start_index=(args.start_index + i) % len(world.starts), rig=bodies[i].rig.name)})
        for i, rid in enumerate(ids)}
    limits = run_limits(args)
    display = ProgressDisplay(f"explore ({count} robots)") if show_progress else None
    try:
        with composition(compose, out, extra_args=extra_args, robots=ids) as (supervisor, bus):
            fleet = FleetHarness({rid: bus.for_robot(rid) for rid in ids}, records, limits=limits,
                                 progress=display, check_failed=supervisor.failure)
            fleet.run()
            fleet.close()
    finally:
        if display is not None:
            display.close()
    if fleet.failure:
        raise RunFailed(fleet.failure)
    parameters = run_parameters(args, first_start_index=args.start_index, rigs=[b.rig.name for b in bodies])
    try:
        return write_team_report(out, records, fleet.team, world, collisions=fleet.collisions(), parameters=parameters)
    except OSError as exc:
        raise RunFailed(describe_os_error(exc, f"cannot write the report to {out}")) from exc
