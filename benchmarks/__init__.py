"""The commands behind ``cogmap bench NAME``: each module has ``main(argv) -> int`` and prints JSON."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

NAMES = ("transport", "sim", "perception", "recognition", "motion", "belief", "planner", "explore", "reach",
         "chaos", "runtime", "determinism", "inprocess", "split", "fleet", "picture_search")


def main(argv: Sequence[str]) -> int:
    """Dispatch ``cogmap bench NAME [options]`` to ``benchmarks.NAME.main``."""
    argv = list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        sys.stdout.write(
            "usage: cogmap bench NAME [--json] [options]\n\n"
            "Benchmarks print one JSON object; targets are in each module's docstring.\n"
            f"NAME is one of: {', '.join(NAMES)}. 'cogmap bench NAME --help' for its options.\n"
        )
        return 0 if argv else 2
    if argv[0] not in NAMES:
        sys.stderr.write(f"cogmap bench: unknown benchmark {argv[0]!r}; choose from {', '.join(NAMES)}\n")
        return 2
    return int(importlib.import_module(f"benchmarks.{argv[0]}").main(argv[1:]) or 0)
