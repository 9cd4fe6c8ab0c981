"""``cogmap view``: a live map of a run in the browser (http://127.0.0.1:PORT/, this machine only).

The page shows, updated live from the bus: the world map (with --world or --map; otherwise the
belief's occupancy grid), the place graph, the believed and true poses and paths, lidar coverage,
and the last decisions with their expected-free-energy terms. It joins a running composition at
any time (it asks the belief for its map), e.g. one started by 'cogmap explore' or 'cogmap up', or
a replay. Without --connect it connects to the one composition 'cogmap ps' lists, if there is
exactly one; else to tcp/127.0.0.1:7447.

  cogmap explore --world warehouse_small --view        # a run with its view (prints the page's address)
  cogmap view --world warehouse_small                  # join a running composition
  cogmap view --connect tcp/127.0.0.1:7447 --port 8080 --robot-id tb3

The page is served on 127.0.0.1 only; to look from another machine use an SSH tunnel
(ssh -L 8765:127.0.0.1:8765 HOST). Ctrl-C stops it.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from evaluation.view import BusFeed, ViewServer
from evaluation.viewmodel import ViewModel
from runtime.bus import ZenohBus, describe_zenoh_error
from runtime.settings import add_connection_args, zenoh_settings_from_args
from runtime.supervisor import running_compositions
from schemas.errors import CogmapError
from worlds.maps import World, load_world

log = logging.getLogger(__name__)
DEFAULT_PORT = 8765


def _world(args: argparse.Namespace) -> World | None:
    if args.map is not None:
        if not args.map.is_file():
            raise CogmapError(f"--map {args.map}: no such file")
        return load_world(str(args.map.resolve()))
    return load_world(args.world) if args.world else None


def _default_connection(args: argparse.Namespace) -> None:
    """Without --connect, join the only running composition (its endpoint and robot id)."""
    if args.connect:
        return
    running = [c for c in running_compositions() if c.get("endpoint")]
    if len(running) == 1:
        comp = running[0]
        args.connect = [comp["endpoint"]]
        if args.robot_id == "tb3" and comp.get("robot_id"):
            args.robot_id = comp["robot_id"]
        log.warning("joining composition %r on %s", comp["name"], comp["endpoint"])


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap view``."""
    parser = argparse.ArgumentParser(prog="cogmap view", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(parser)
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"TCP port of the page on 127.0.0.1 (default {DEFAULT_PORT}; 0 picks a free one)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--world", help="draw this shipped world's map under the run (warehouse_mini, ...)")
    where.add_argument("--map", type=Path, help="draw this ROS map_server yaml under the run")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s view %(levelname)s %(message)s")
    if not 0 <= args.port <= 65535:
        parser.error(f"--port {args.port}: expected 0-65535")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        world = _world(args)
        _default_connection(args)
        model = ViewModel(world)
        try:
            server = ViewServer(model, port=args.port, robot_id=args.robot_id)
        except OSError as exc:
            raise CogmapError(f"cannot serve on 127.0.0.1:{args.port}: {exc.strerror or exc}") from exc
        try:
            with ZenohBus.open(zenoh_settings_from_args(args), robot_id=args.robot_id) as bus:
                feed = BusFeed(bus, model)
                server.start()
                sys.stderr.write(f"cogmap view: {server.url} (robot {args.robot_id}; Ctrl-C to stop)\n")
                sys.stderr.flush()
                try:
                    while not stop.wait(0.5):
                        pass
                except KeyboardInterrupt:
                    pass
                finally:
                    feed.close()
        finally:
            server.close()
    except CogmapError as exc:
        sys.stderr.write(f"cogmap view: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 0
    except Exception as exc:  # zenoh raises its own ZError type when it cannot connect
        if type(exc).__module__.startswith("zenoh") or "zenoh" in type(exc).__name__.lower():
            sys.stderr.write(f"cogmap view: cannot connect to {', '.join(args.connect or ['the router'])}: "
                             f"{describe_zenoh_error(exc)}\n")
            return 1
        raise
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
