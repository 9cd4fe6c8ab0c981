"""``cogmap explore``: explore a world with the whole system and write a report folder.

It starts a router and the five services under the supervisor (from ``compose/sim.toml`` with the
world, seed, start, planner and scenario filled in), sends an explore mission, shows a live progress
bar, ends when the planner says exploration is complete or a limit is hit, stops every process and
writes ``metrics.json``, ``trajectory.csv``, ``coverage.csv``, ``decisions.csv`` (every decision and its
reason), ``map.png``, ``coverage.png`` and ``drift.png``, the occupancy grid the lidar built as a ROS map
in the world frame (``map.pgm`` + ``map.yaml``: ``--map`` and Nav2's map server load it) and the
cognitive map (``cogmap.json``: places in both frames, views, transitions). With ``--return-home`` the
robot then drives back to its start.
Checkpoints (the belief's map, perception's views) live in ``OUT/state/`` so ``--resume OUT``
continues a stopped or crashed run.
With ``--robots K`` K robots explore the world together (``evaluation/fleet.py``): each robot's report
goes into ``OUT/r0/``, ``OUT/r1/``, ..., the team's into ``OUT`` (``metrics.json`` per robot and for the
team, ``team_coverage.csv``/``.png``, ``map.png`` with each robot's path in its colour).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from evaluation.harness import Harness, Limits
from evaluation.preflight import check_run, world_param
from evaluation.progress import ProgressDisplay
from evaluation.record import free_path, recording
from evaluation.report import RunRecord, load_record, write_report
from evaluation.view import attached_view
from runtime.bus import ZenohBus
from runtime.compose import Compose, load_compose
from runtime.files import describe_os_error
from runtime.supervisor import Supervisor, parse_service_sets
from schemas.errors import CogmapError, ConfigError
from schemas.mission import MissionKind
from schemas.rig import rig_named
from schemas.robot import RobotBody
from worlds.errors import WorldError
from worlds.maps import WORLD_NAMES, resolve_yaml

log = logging.getLogger(__name__)
AGENT_SERVICES = ("simulator", "perception", "belief", "planner", "motion")
PLANNERS = ("aif", "frontier", "oracle")
STARTUP_S = 30.0
"""How long the services may take to come up; the oracle gets ``ORACLE_STARTUP_S`` (it casts its views first)."""
ORACLE_STARTUP_S = 300.0


def cache_dir(given: Path | None = None) -> Path:
    """The folder of shared caches (coverage ceilings).

    ``given``, else ``$COGMAP_CACHE_DIR``, else ``~/.cache/cogmap``.
    """
    if given is not None:
        return given
    env = os.environ.get("COGMAP_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "cogmap"


class RunFailed(CogmapError):
    """A service stopped on a fatal error (a full or read-only disk, a bad checkpoint); the message says which."""


def parse_pose(text: str) -> tuple[float, float, float]:
    """``X,Y[,YAW]`` in metres and radians."""
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected X,Y[,YAW] in metres/radians, got {text!r}") from exc
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y[,YAW], got {text!r}")
    return (parts[0], parts[1], parts[2] if len(parts) == 3 else 0.0)


def add_run_args(parser: argparse.ArgumentParser) -> None:
    """World, robot and limit flags shared by ``explore`` and ``bench explore``."""
    parser.add_argument("--world", default="warehouse_large",
                        help=f"shipped world: {', '.join(WORLD_NAMES)} (default warehouse_large)")
    parser.add_argument("--map", type=Path, help="any ROS map_server yaml, or a folder holding one (e.g. from "
                        "'cogmap world generate'), instead of --world")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the simulator and planner")
    parser.add_argument("--start", type=parse_pose, help="start pose X,Y,YAW (default: the world's first start)")
    parser.add_argument("--start-index", type=int, default=0, help="which start of starts.toml (0-4)")
    parser.add_argument("--planner", choices=PLANNERS, default="aif",
                        help="aif (the agent), frontier (the explore_lite-like baseline) or oracle (next-best-view "
                        "on the true map: a lower bound, evaluation only; open profile only)")
    parser.add_argument("--scenario", type=Path, help="scenario TOML (moved obstacles, faults, drift)")
    parser.add_argument("--rig", default=None, metavar="NAME",
                        help="the robot's sensor rig: tb3 (360-degree lidar, three cameras), forward (270-degree "
                        "lidar, one 90-degree camera) or lidar_only (default: the compose file's, else tb3)")
    limits = Limits()
    parser.add_argument("--max-distance", type=float, default=limits.max_distance_m, metavar="M",
                        help=f"stop after M metres (default {limits.max_distance_m:g})")
    parser.add_argument("--max-steps", type=int, default=limits.max_steps, metavar="N",
                        help=f"stop after N decisions (default {limits.max_steps})")
    parser.add_argument("--max-wall-s", type=float, default=limits.max_wall_s,
                        help=f"stop after this many wall seconds (default {limits.max_wall_s:g})")
    parser.add_argument("--set", action="append", default=[], metavar="SERVICE.KEY=VALUE",
                        help="override a service parameter, e.g. --set planner.mcts.num_simulations=60")
    parser.add_argument("--compose", default="sim",
                        help="base composition: sim (default), secure (authentication, access control) or "
                        "onboard (the belief and planner run on another host: compose/offboard.toml there)")
    parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                        help="another endpoint for the run's router (its own is a free loopback port), e.g. "
                        "tcp/ROBOT_HOST:7447 that another host's router links to; repeatable")
    parser.add_argument("--router-connect", action="append", default=[], metavar="ENDPOINT",
                        help="link the run's router to another host's router, router to router; repeatable")
    parser.add_argument("--robots", type=int, default=None, metavar="K",
                        help="K robots explore the world together (r0, r1, ...): one simulator hosts them all, "
                        "each has its own perception, belief, planner and motion, they start at K distinct starts "
                        "of the world (from --start-index on) and coordinate through the bus; the report has each "
                        "robot's and the team's (default: one robot, as without the flag)")
    parser.add_argument("--rigs", default=None, metavar="A,B,...",
                        help="with --robots: each robot's sensor rig, one per robot (e.g. tb3,forward,lidar_only; "
                        "default: every robot has --rig's, else the compose file's)")
    parser.add_argument("--cache", type=Path, default=None, metavar="DIR",
                        help="folder of computed coverage ceilings shared by runs (default $COGMAP_CACHE_DIR, "
                        "else ~/.cache/cogmap)")


def build_compose(args: argparse.Namespace, out: Path, *, name: str) -> Compose:
    """The composition of one run: ``compose/sim.toml`` with the run's parameters."""
    compose = load_compose(getattr(args, "compose", None) or "sim")
    services = {k: v.model_copy(deep=True) for k, v in compose.services.items()}
    sim = services["simulator"].params
    if args.map is not None:
        if not args.map.exists():
            raise ConfigError(f"--map {args.map}: no such file or folder")
        try:
            sim["world"] = str(resolve_yaml(str(args.map)).resolve())
        except WorldError as exc:
            raise ConfigError(f"--map {args.map}: {exc}") from exc
    else:
        sim["world"] = args.world
    sim["seed"] = args.seed
    limits = Limits()
    sim["interventions"] = {"enabled": True, "no_progress_s": limits.no_progress_s, "progress_m": limits.progress_m}
    sim["start_index"] = args.start_index
    if args.start is not None:
        sim["start"] = list(args.start)
    if args.scenario is not None:
        if not args.scenario.is_file():
            raise ConfigError(f"--scenario {args.scenario}: no such file")
        sim["scenario"] = str(args.scenario.resolve())
    services["simulator"].params["state_dir"] = str((out / "state" / "simulator").resolve())
    services["perception"].params["state_dir"] = str((out / "state" / "perception").resolve())
    services["belief"].params["checkpoint_dir"] = str((out / "state" / "belief").resolve())
    sim["ceiling_cache_dir"] = str((cache_dir(getattr(args, "cache", None)) / "ceilings").resolve())
    planner = services["planner"]
    planner.params["state_dir"] = str((out / "state" / "planner").resolve())
    if args.planner == "oracle":
        if compose.security.enabled:
            raise ConfigError("--planner oracle reads the ground truth, which the secure profile's access control "
                              "keeps from the planner: run it with --compose sim")
        planner.module = "evaluation.oracle"
        planner.params["world"] = world_param(sim)
    else:
        planner.params["strategy"] = args.planner
    planner.params["seed"] = args.seed
    robot = compose.robot
    if getattr(args, "rig", None) is not None:
        try:
            rig = rig_named(args.rig)
        except ValueError as exc:
            raise ConfigError(f"--rig: {exc}") from exc
        robot = (robot or RobotBody()).model_copy(update={"rig": rig})
    router = compose.router.model_copy(update={
        "listen": ["tcp/127.0.0.1:0", *(getattr(args, "listen", None) or [])],
        "connect": [*compose.router.connect, *(getattr(args, "router_connect", None) or [])]})
    return compose.model_copy(update={"name": name, "services": services, "router": router, "robot": robot})


@contextmanager
def composition(compose: Compose, out: Path, *, extra_args: dict[str, list[str]] | None = None,
                startup_s: float = STARTUP_S, robots: Sequence[str] | None = None
                ) -> Iterator[tuple[Supervisor, ZenohBus]]:
    """Run ``compose`` under a supervisor (logs in ``out/logs``) and open a bus to it as the operator.

    ``robots``: a fleet's robot ids, each of which must have its five services up (default: the composition's).

    Raises:
        ConfigError: a service did not come up within ``startup_s``.
    """
    stop = threading.Event()
    supervisor = Supervisor(compose, run_dir=out, extra_args=extra_args)
    supervisor.start()

    def watch() -> None:
        while not stop.wait(0.1):
            supervisor.poll()

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        with ZenohBus.open(supervisor.client_settings(), robot_id=compose.robot_id) as bus:
            deadline = time.monotonic() + startup_s
            buses = [bus.for_robot(rid) for rid in robots] if robots else [bus]

            def missing_services() -> set[str]:
                if len(buses) == 1:
                    return {str(name) for name in set(AGENT_SERVICES) - buses[0].alive_services()}
                return {f"{b.robot_id}/{name}" for b in buses for name in set(AGENT_SERVICES) - b.alive_services()}

            while (missing := missing_services()) and time.monotonic() < deadline:
                if (failed := supervisor.failure()) is not None:
                    raise RunFailed(failed)
                time.sleep(0.1)
            if missing:
                remote = sorted(missing - set(supervisor.children))
                elsewhere = (f"; {', '.join(remote)} must join from another host (e.g. cogmap up "
                             f"compose/offboard.toml --router-connect tcp/THIS_HOST:PORT, with --listen here)"
                             if remote else "")
                raise ConfigError(f"services did not come up within {startup_s:.0f} s: {sorted(missing)} "
                                  f"(logs in {out / 'logs'}){elsewhere}")
            yield supervisor, bus
    finally:
        stop.set()
        watcher.join(2)
        supervisor.stop()


def run_parameters(args: argparse.Namespace, **specific: Any) -> dict[str, Any]:
    """The run's parameters as its report keeps them: the ``add_run_args`` flags every run shares, then ``specific``."""
    return {"seed": args.seed, "planner": args.planner, **specific, "max_distance_m": args.max_distance,
            "max_steps": args.max_steps, "overrides": list(args.set)}


def run_limits(args: argparse.Namespace) -> Limits:
    """The harness limits the ``add_run_args`` flags set."""
    return Limits(max_steps=args.max_steps, max_distance_m=args.max_distance, max_wall_s=args.max_wall_s)


def run_exploration(args: argparse.Namespace, out: Path, *, show_progress: bool, resume: bool = False,
                    during: Callable[[Harness, Supervisor], None] | None = None, record_run: bool = False
                    ) -> dict[str, Any]:
    """Run one exploration into ``out`` and return its metrics.

    Args:
        args: The parsed ``add_run_args`` flags.
        out: Report folder (checkpoints in ``out/state``, logs in ``out/logs``).
        show_progress: Draw the progress bar on stderr.
        resume: Keep the checkpoints and the saved record instead of starting afresh.
        during: Called at every turn of the harness loop with the harness and the supervisor
            (``cogmap bench chaos`` kills processes from here).
        record_run: Record the run to ``out/run.mcap`` (``run-2.mcap``... if it exists), see ``evaluation/record.py``.
    """
    compose = build_compose(args, out, name=f"explore-{os.getpid()}")
    extra_args = parse_service_sets(args.set)
    world = check_run(args, compose, extra_args, out, flag="--resume" if resume else "--out")
    if not resume:
        for stale in (out / "state").glob("*/*") if (out / "state").exists() else []:
            stale.unlink()
    record_path = out / "state" / "harness.json"
    saved = load_record(record_path) if resume else None
    record = saved or RunRecord(world=world.name, parameters=run_parameters(
        args, start_index=args.start_index, rig=(compose.robot or RobotBody()).rig.name,
        start=list(args.start) if args.start else None,
        scenario=str(args.scenario.resolve()) if args.scenario else None))
    limits = run_limits(args)
    display = ProgressDisplay("explore") if show_progress else None
    try:
        startup_s = ORACLE_STARTUP_S if args.planner == "oracle" else STARTUP_S
        with composition(compose, out, extra_args=extra_args, startup_s=startup_s) as \
                (supervisor, bus), \
                attached_view(bus, world, port=getattr(args, "view_port", None)), \
                recording(bus, free_path(out / "run.mcap") if record_run else None):
            harness = Harness(bus, record, limits=limits, progress=display,
                              record_path=record_path,
                              on_tick=(lambda h: during(h, supervisor)) if during is not None else None,
                              check_failed=supervisor.failure)
            harness.run(MissionKind.EXPLORE, return_home=bool(getattr(args, "return_home", False)))
            harness.close()
    finally:
        if display is not None:
            display.close()
    if record.failure:
        raise RunFailed(record.failure)
    try:
        return write_report(out, record, world)
    except OSError as exc:
        raise RunFailed(describe_os_error(exc, f"cannot write the report to {out}")) from exc


def fail(prog: str, line: str) -> int:
    """Write ``PROG: error: LINE`` (one line, as argparse does) to stderr; the exit code 2."""
    sys.stderr.write(f"{prog}: error: {' '.join(line.split())}\n")
    return 2


def _interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def _report_fleet(args: argparse.Namespace, out: Path) -> int:
    """Run a fleet (``--robots K``) and say what the team did."""
    from evaluation.fleet import run_fleet

    metrics = run_fleet(args, out, show_progress=not args.quiet)
    if args.json:
        sys.stdout.write(json.dumps(metrics, indent=1) + "\n")
    else:
        robots = ", ".join(f"{rid} {r['distance_m']:.1f} m" for rid, r in metrics["robots"].items())
        sys.stderr.write(f"team report written to {out}/ ({metrics['robot_count']} robots: team coverage "
                         f"{metrics['team_coverage_fraction'] * 100:.1f}% in {metrics['sim_time_s']:.0f} s simulated, "
                         f"{robots}; overlap {metrics['overlap_fraction'] * 100:.0f}%, {metrics['robot_collisions']} "
                         f"collisions, {metrics['interventions']} interventions)\n")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap explore``."""
    parser = argparse.ArgumentParser(prog="cogmap explore", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.add_argument("--out", type=Path, default=Path("runs/explore"), help="report folder (default runs/explore)")
    parser.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR from its checkpoints")
    parser.add_argument("--json", action="store_true", help="print metrics.json to stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--view", action="store_true", help="serve the live map on http://127.0.0.1:8765/")
    parser.add_argument("--view-port", type=int, metavar="P", help="port of --view (0: a free one; implies --view)")
    parser.add_argument("--return-home", action="store_true",
                        help="when exploration ends, drive back to the start (a reach mission to the believed "
                        "origin); metrics.json then says returned_home (true position within 0.5 m of the true "
                        "start) and home_distance_m")
    parser.add_argument("--record", action="store_true",
                        help="record the run to OUT/run.mcap (open it in Foxglove; cogmap replay plays it back)")
    args = parser.parse_args(argv)
    if args.view and args.view_port is None:
        args.view_port = 8765
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s explore %(levelname)s %(message)s")
    out = args.resume or args.out
    if args.resume is not None and not (out / "state").is_dir():
        parser.error(f"--resume {out}: no checkpoints in {out / 'state'}")
    if args.planner == "oracle" and args.return_home:
        parser.error("--return-home needs a planner that reaches goals: the oracle only explores")
    if args.rigs is not None and args.robots is None:
        return fail("cogmap explore", "--rigs is for several robots: give --robots K too")
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        if args.robots is not None:
            return _report_fleet(args, out)
        metrics = run_exploration(args, out, show_progress=not args.quiet, resume=args.resume is not None,
                                  record_run=args.record)
    except CogmapError as exc:
        return fail("cogmap explore", str(exc))
    except OSError as exc:
        return fail("cogmap explore", describe_os_error(exc, f"cannot write to {out}"))
    except KeyboardInterrupt:
        log.error("interrupted: every process was stopped; checkpoints are in %s (cogmap explore --resume %s)",
                  out / "state", out)
        return 130
    if args.json:
        sys.stdout.write(json.dumps(metrics, indent=1) + "\n")
    else:
        sys.stderr.write(f"report written to {out}/ (coverage {metrics['coverage_fraction'] * 100:.1f}% in "
                         f"{metrics['distance_m']:.1f} m, {metrics['interventions']} interventions)\n")
        if metrics.get("returned_home") is not None:
            sys.stderr.write(f"{'returned home' if metrics['returned_home'] else 'did not return home'}: "
                             f"{metrics['home_distance_m'] or 0.0:.1f} m on the way home, ended "
                             f"{metrics['home_error_m']} m from the start\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
