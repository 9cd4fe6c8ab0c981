"""Checks before a run starts: every mistake of the command line is one line, before any process starts.

``check_run`` validates what ``cogmap explore`` (and the benchmarks built on it) were given: the limits
are positive, the seed is not negative, the world, map, scenario and start pose load and make sense
(a start that is finite, inside the map and not in a wall; a start index the world has), every
``--set SERVICE.KEY=VALUE`` names a service of the composition and a key its configuration model
has, with a valid value, and the output folder can be written. Each service's configuration is
validated with its own pydantic model, found through the module the composition runs
(``runtime.compose.service_config_model``), so a mistake is not discovered by a child process that
then crash-loops for 30 s with the reason in its log.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from runtime.compose import Compose, service_config_model
from runtime.files import describe_os_error
from runtime.settings import build_config, parse_value, set_dotted
from schemas.errors import ConfigError
from schemas.limits import MAX_COUNT
from schemas.robot import RobotBody
from worlds.maps import World, load_world
from worlds.scenario import load_scenario


def check_limits(args: argparse.Namespace) -> None:
    """The run's limits, seed and start flags, by value alone.

    Raises:
        ConfigError: a limit is not positive, the seed is negative, the start is not a finite pose.
    """
    for flag, value in (("--max-distance", args.max_distance), ("--max-steps", args.max_steps),
                        ("--max-wall-s", args.max_wall_s)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{flag} must be a positive number, got {value}")
    if not 0 <= args.seed < 2**32:
        raise ConfigError(f"--seed must be between 0 and 2**32 - 1, got {args.seed}")
    if args.start_index < 0:
        raise ConfigError(f"--start-index must be 0 or more, got {args.start_index}")
    if args.start is not None and not all(math.isfinite(v) and abs(v) < MAX_COUNT for v in args.start):
        raise ConfigError(f"--start {','.join(str(v) for v in args.start)}: not a finite pose X,Y[,YAW]")


def check_start(args: argparse.Namespace, world: World, body: RobotBody) -> None:
    """The start pose or index against the world: inside the map, out of the walls, an index it has.

    Raises:
        ConfigError: the world has no free cell, or the start is outside it, in or against a wall.
    """
    if not world.free.any():
        raise ConfigError(f"world {world.name} has no free cell: nothing to explore")
    if args.start is not None:
        x, y = args.start[0], args.start[1]
        x0, y0, x1, y1 = world.extent
        where = f"--start {x:g},{y:g}"
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise ConfigError(f"{where} is outside the map of {world.name} (x {x0:g} to {x1:g} m, "
                              f"y {y0:g} to {y1:g} m)")
        if not world.is_free(x, y) or world.clearance_m(x, y) < body.radius_m:
            raise ConfigError(f"{where} is in or against a wall of {world.name} (the robot needs "
                              f"{body.radius_m:g} m of clearance; {world.clearance_m(x, y):.2f} m there)")
    elif world.starts and args.start_index >= len(world.starts):
        raise ConfigError(f"--start-index {args.start_index}: {world.name} has {len(world.starts)} start poses "
                          f"(0 to {len(world.starts) - 1})")
    elif not world.starts and args.start_index > 0:
        raise ConfigError(f"--start-index {args.start_index}: {world.name} has no start poses (use --start X,Y,YAW)")


def service_overrides(items: list[str]) -> dict[str, object]:
    """``--set KEY=VALUE`` arguments (as the supervisor passes them to one service) as a nested dict."""
    tree: dict[str, object] = {}
    pairs = [items[i + 1] for i in range(len(items) - 1) if items[i] == "--set"]
    for item in pairs:
        key, _sep, value = item.partition("=")
        set_dotted(tree, key, parse_value(value))
    return tree


def check_services(compose: Compose, extra_args: dict[str, list[str]]) -> None:
    """Every ``--set`` names a service of ``compose``; every service's configuration validates.

    Raises:
        ConfigError: an unknown service, an unknown key or a bad value (the message names it).
    """
    unknown = sorted(set(extra_args) - set(compose.services))
    if unknown:
        raise ConfigError(f"--set {unknown[0]}.*: no service {unknown[0]!r} in the composition (services: "
                          f"{', '.join(compose.services)})")
    for name, entry in compose.services.items():
        if not entry.enabled:
            continue
        model = service_config_model(compose.module_of(name))
        if model is None:
            continue
        overrides = service_overrides(extra_args.get(name, []))
        build_config(model, [compose.params_of(name), overrides], what=name)


def check_writable(folder: Path, *, flag: str) -> None:
    """``folder`` can be created and written (a read-only or full disk is one line now, not a traceback later).

    Raises:
        ConfigError: it cannot.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".cogmap-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(describe_os_error(exc, f"{flag} {folder}: cannot write there")) from exc


def world_param(sim: dict[str, Any]) -> str:
    """The world a simulator with these parameters loads (a scenario's own world wins)."""
    if sim.get("scenario"):
        scenario = load_scenario(sim["scenario"])
        if scenario.world:
            return scenario.world
    return str(sim.get("map_path") or sim["world"])


def world_of(compose: Compose) -> str:
    """The world the simulator will load: a scenario's own world wins over the configured one."""
    return world_param(compose.services["simulator"].params)


def check_run(args: argparse.Namespace, compose: Compose, extra_args: dict[str, list[str]], out: Path, *,
              flag: str = "--out") -> World:
    """All of the above, in the order a person would fix them; returns the world the run will use.

    Raises:
        ConfigError: the first mistake found (worlds and scenarios raise their own ``CogmapError``).
    """
    check_limits(args)
    check_services(compose, extra_args)
    world = load_world(world_of(compose))
    check_start(args, world, compose.robot or RobotBody())
    check_writable(out, flag=flag)
    return world
