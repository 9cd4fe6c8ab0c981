"""The ``cogmap`` command line: run compositions, watch the key space, run benchmarks and missions.

Each sub-command lives in its own module and is imported only when used, so ``cogmap --help`` is
fast and a broken optional part does not break the others.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# name -> (module, one-line help); each module has main(argv) -> int and its own --help
COMMANDS: dict[str, tuple[str, str]] = {
    "up": ("cli.compositions", "start a composition (router + services) from a compose TOML file"),
    "ps": ("cli.compositions", "list the services of running compositions"),
    "down": ("cli.compositions", "stop a running composition"),
    "monitor": ("runtime.monitor", "per-key rate, size and last message of the key space"),
    "graph": ("runtime.monitor", "live services and the keys each publishes and subscribes"),
    "explore": ("evaluation.explore", "explore a world with the whole system and write a report"),
    "reach": ("evaluation.reach", "drive to a goal (image or pose) in an explored map"),
    "view": ("cli.view", "a live map of a run in the browser (127.0.0.1 only)"),
    "record": ("evaluation.record", "record the key space to an MCAP file (raw messages + Foxglove channels)"),
    "replay": ("evaluation.replay", "publish a recording on zenoh again; --info describes it"),
    "sim": ("cli.sim", "simulator tools: 'cogmap sim snapshot' draws what the robot sees"),
    "world": ("cli.world", "worlds: 'cogmap world generate' writes an office, house or warehouse, 'show' draws one"),
    "bench": ("benchmarks", "benchmarks that print JSON: transport, sim, perception, motion, belief, planner, "
                            "explore, chaos, determinism, split, fleet"),
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cogmap`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="cogmap",
        description="cogmap: active-inference topological exploration and navigation over zenoh.",
        epilog="Run 'cogmap COMMAND --help' for the options of a command.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, text) in COMMANDS.items():
        sub.add_parser(name, help=text, add_help=False)
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        parser.error(f"unknown command {name!r}; choose from {', '.join(COMMANDS)}")
    module = importlib.import_module(COMMANDS[name][0])
    entry = getattr(module, f"main_{name}", None) or module.main
    return int(entry(rest) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
