"""``cogmap bench determinism``: the same world, start and seed give the same run, on a loaded machine.

It runs one exploration ``--runs`` times (default 3) while ``--burners`` processes (default: one per
CPU) spin at full speed, and compares what each run did with the first one: every decision (step,
mode, action, target place, goal id) and the true trajectory at every control tick (tick, pose to
the micrometre). In lockstep what is decided must depend on simulated time and message order only,
never on how fast the machine is: the wall-clock timers that remain (republishing, re-sent missions,
resent commands, scan and camera waits) may only repeat what was already said.

Prints ``{"runs": 3, "identical_runs": 3, ...}``: ``identical_runs`` counts the runs identical to the
first (itself included), ``first_difference`` says where the first differing run parted.

Target (issue 17): ``identical_runs`` equals ``runs``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from evaluation.explore import add_run_args, run_exploration
from evaluation.report import RunRecord, load_record

Signature = tuple[list[tuple[Any, ...]], list[tuple[Any, ...]]]


def signature(record: RunRecord) -> Signature:
    """What a run decided and where the robot went: decisions, and the true pose at every tick.

    Wall-clock quantities (latencies, wall time) are left out; poses are rounded to 1e-6 m and rad.
    """
    decisions = [(d.step, d.mode, d.action, d.target_place_id, d.stage, d.goal_place_id) for d in record.decisions]
    poses = [(t.tick, round(t.x_m, 6), round(t.y_m, 6), round(t.yaw_rad, 6)) for t in record.truth]
    return decisions, poses


def first_difference(a: Signature, b: Signature) -> dict[str, Any] | None:
    """Where ``b`` parts from ``a``: the first differing decision or pose, or None if they are the same.

    Examples:
        >>> first_difference(([(0, "explore", 1, 2, "s", 3)], [(0, 0.0, 0.0, 0.0)]),
        ...                  ([(0, "explore", 1, 2, "s", 3)], [(0, 0.0, 0.0, 0.0)])) is None
        True
        >>> first_difference(([(0, "explore", 1, 2, "s", 3)], []), ([(0, "explore", 4, 2, "s", 3)], []))
        {'what': 'decision', 'index': 0, 'first': [0, 'explore', 1, 2, 's', 3], 'other': [0, 'explore', 4, 2, 's', 3]}
    """
    for what, xs, ys in (("decision", a[0], b[0]), ("pose", a[1], b[1])):
        for i, (x, y) in enumerate(zip(xs, ys, strict=False)):
            if x != y:
                return {"what": what, "index": i, "first": list(x), "other": list(y)}
        if len(xs) != len(ys):
            return {"what": what, "index": min(len(xs), len(ys)), "first": len(xs), "other": len(ys),
                    "note": "one run has more"}
    return None


@contextmanager
def cpu_burners(count: int) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``count`` processes spinning at full speed until the block ends (each is stopped by its pid)."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True:\n    pass\n"], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(count)]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait(5)


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap bench determinism``: print the comparison JSON."""
    parser = argparse.ArgumentParser(prog="cogmap bench determinism", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.set_defaults(world="warehouse_small", max_steps=60, max_wall_s=600.0)
    parser.add_argument("--runs", type=int, default=3, help="explorations to compare (default 3)")
    parser.add_argument("--burners", type=int, default=os.cpu_count() or 2,
                        help="CPU-burning processes during the runs (default: one per CPU; 0: none)")
    parser.add_argument("--out", type=Path, default=Path("runs/determinism"), help="report folders: OUT/run<k>")
    parser.add_argument("--json", action="store_true", help="print JSON (the default and only format)")
    args = parser.parse_args(argv)
    if args.runs < 2:
        parser.error("--runs must be at least 2")
    if args.burners < 0:
        parser.error("--burners must be 0 or more")
    signatures: list[Signature] = []
    metrics: list[dict[str, Any]] = []
    with cpu_burners(args.burners):
        for k in range(args.runs):
            out = args.out / f"run{k}"
            metrics.append(run_exploration(args, out, show_progress=False))
            record = load_record(out / "state" / "harness.json")
            if record is None:
                sys.stderr.write(f"cogmap bench determinism: error: run {k} left no record in {out}\n")
                return 2
            signatures.append(signature(record))
    differences = [first_difference(signatures[0], s) for s in signatures]
    result = {
        "world": args.world, "seed": args.seed, "planner": args.planner, "runs": args.runs, "burners": args.burners,
        "identical_runs": sum(d is None for d in differences),
        "first_difference": next((d | {"run": k} for k, d in enumerate(differences) if d is not None), None),
        "decisions": [len(s[0]) for s in signatures], "ticks": [len(s[1]) for s in signatures],
        "distance_m": [m["distance_m"] for m in metrics],
        "coverage_fraction": [m["coverage_fraction"] for m in metrics],
        "wall_s": [m["wall_s"] for m in metrics], "kicks": [m.get("stall_kicks") for m in metrics],
    }
    sys.stdout.write(json.dumps(result) + "\n")
    return 0
