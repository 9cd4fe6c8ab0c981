"""``cogmap bench belief``: the belief service's step as it runs, at 100, 1,000 and 10,000 places.

An in-process exploration (``benchmarks.drive.ExploreDrive``: the simulator's lidar, the belief
and planner handlers, motion and perception stood in for) drives until the map holds N places,
then times the next ``--window`` observations: each is one ``BeliefHandler.handle`` of an
``Observation`` with a real 360-beam scan (inference, learning, expansion, the visibility grid,
the scan match, frontier links, novelty, the checkpoint and the outgoing messages), the very call
the service makes. Default world: ``campus`` (a 2,000 m² warehouse, office and warehouse side by
side, joined by doors: a full exploration makes more than 10,000 places); ``--world warehouse``
(or office, house, a shipped name) for one building.

Prints one JSON object: ``step_ms_p50_at_N`` / ``step_ms_p99_at_N`` (wall time of the handle),
``step_cpu_ms_p50_at_N`` (its process CPU time: less sensitive to a loaded machine),
``checkpoint_ms_p50_at_N`` / ``checkpoint_ms_p99_at_N`` (the checkpoint part of the step),
``map_update_places_p99_at_N`` (places in one ``MapUpdate``: the bus delta), ``rss_mb_at_N``
(resident memory of this process, which also holds the simulator and the planner), and
``load_avg`` before and after. A size the exploration did not reach is left out (``places_reached``
says how far it got).

Targets (issue 14): step p50 <= 10 ms at 1,000 places, <= 25 ms at 10,000; p99 <= 50 ms at
10,000; checkpoint p50 <= 5 ms at 10,000; RSS <= 300 MB at 10,000.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from benchmarks.drive import ExploreDrive, bench_world
from services.belief.adapter import BeliefHandler
from services.belief.config import BeliefServiceConfig


def percentile(values: Sequence[float], q: float) -> float | None:
    """The ``q``-th percentile (0-100) of ``values``, rounded to microseconds (None if empty)."""
    return round(float(np.percentile(np.asarray(values), q)), 3) if len(values) else None


def rss_mb() -> float:
    """Resident memory of this process now, MB (``/proc/self/status``)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return round(int(line.split()[1]) / 1024.0, 1)
    return 0.0


class CheckpointTimer:
    """Wraps the handler's checkpoint call (``BeliefHandler.checkpoint``) and records its wall time."""

    def __init__(self, handler: BeliefHandler) -> None:
        self.samples_ms: list[float] = []
        inner: Callable[..., Any] = handler.checkpoint

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.samples_ms.append((time.perf_counter() - t0) * 1000.0)

        handler.checkpoint = timed  # type: ignore[method-assign]


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    """``key=value`` pairs (values JSON, else strings) for ``BeliefServiceConfig``."""
    out: dict[str, Any] = {}
    for item in items:
        key, _, raw = item.partition("=")
        try:
            out[key] = json.loads(raw)
        except ValueError:
            out[key] = raw
    return out


def run(world: str, sizes: Sequence[int], *, window: int, seed: int, max_steps: int,
        belief_overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Drive until each size, time ``window`` steps there; the JSON fields of ``main``."""
    drive = ExploreDrive(bench_world(world), seed=seed,
                         belief_config=BeliefServiceConfig(**(belief_overrides or {})))
    timer = CheckpointTimer(drive.belief)
    result: dict[str, Any] = {"world": drive.world.name, "window": window, "load_avg_before": os.getloadavg()[0]}
    pending = sorted(sizes)
    started = time.perf_counter()
    while pending and len(drive.steps) < max_steps and not drive.done:
        drive.step()
        if drive.place_count < pending[0]:
            continue
        size = pending.pop(0)
        first = len(drive.steps)
        ck_first = len(timer.samples_ms)
        cpu_window: list[float] = []
        while len(drive.steps) < first + window and not drive.done:
            drive.step()
            cpu_window.append(drive.steps[-1].belief_cpu_ms)
        steps = drive.steps[first:]
        result.update({
            f"step_ms_p50_at_{size}": percentile([s.belief_ms for s in steps], 50),
            f"step_ms_p99_at_{size}": percentile([s.belief_ms for s in steps], 99),
            f"step_cpu_ms_p50_at_{size}": percentile(cpu_window, 50),
            f"checkpoint_ms_p50_at_{size}": percentile(timer.samples_ms[ck_first:], 50),
            f"checkpoint_ms_p99_at_{size}": percentile(timer.samples_ms[ck_first:], 99),
            f"map_update_places_p99_at_{size}": percentile([s.map_update_places for s in steps], 99),
            f"rss_mb_at_{size}": rss_mb(),
            f"places_window_{size}": [steps[0].places, steps[-1].places] if steps else None,
        })
    result.update({"places_reached": drive.place_count, "steps": len(drive.steps),
                   "wall_s": round(time.perf_counter() - started, 1), "load_avg_after": os.getloadavg()[0]})
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object."""
    parser = argparse.ArgumentParser(prog="cogmap bench belief", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print only the JSON object (the default output)")
    parser.add_argument("--quick", action="store_true", help="100 and 1,000 places in a 2,000 m² warehouse, "
                        "30 steps each")
    parser.add_argument("--world", default="campus", help="campus (default), warehouse, office, house or a "
                        "shipped world")
    parser.add_argument("--sizes", default="100,1000,10000", help="comma-separated place counts")
    parser.add_argument("--window", type=int, default=100, help="steps timed at each size")
    parser.add_argument("--seed", type=int, default=0, help="simulator and planner seed")
    parser.add_argument("--max-steps", type=int, default=20_000, help="give up after this many steps")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                        help="belief parameter, e.g. --set visibility_extent_m=300")
    args = parser.parse_args(argv)
    world, sizes, window = args.world, [int(s) for s in args.sizes.split(",")], args.window
    if args.quick:
        world, sizes, window = "warehouse", [100, 1000], 30
    result = run(world, sizes, window=window, seed=args.seed, max_steps=args.max_steps,
                 belief_overrides=parse_sets(args.sets))
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
