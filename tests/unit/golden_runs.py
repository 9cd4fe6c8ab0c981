"""Digests of in-process explorations, step by step: the map deltas, belief states and decisions.

``digests(world, steps)`` runs ``benchmarks.drive.ExploreDrive`` (real lidar sweeps, the belief and
planner handlers) and hashes, per step, every field of the ``MapUpdate``, ``BeliefState`` and
``Decision`` the services published (floats exactly, latencies left out). The digests of the code
before the incremental and vectorised rewrites of issue 14 are stored in ``data/golden_runs.json``
(``python -m tests.unit.golden_runs`` writes them); a test compares today's with them, so the same
observations still give the same map and the same decisions.

The digests are of exact floats, so they must not depend on the CPU. NumPy's AVX-512 kernels
(X86_V4: SVML sine, cosine, exponential and logarithm in float64) round differently from the libm
calls that every other x86-64 level makes, and OpenCV dispatches AVX-512 paths of its own: digests
made on an AVX-512 machine differed from an AVX2 machine's at a few steps without changing a
decision. ``portable_digests`` therefore runs the exploration in a fresh interpreter with both
libraries' AVX-512 paths switched off (``PORTABLE_FLOATS``); on a machine without AVX-512 that
changes nothing (measured: the digests are the same with X86_V3 switched off too).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from benchmarks.drive import ExploreDrive, bench_world
from schemas.base import Message
from schemas.belief import BeliefState, MapUpdate
from schemas.planner import Decision
from services.planner.config import PlannerConfig

GOLDEN = Path(__file__).parent / "belief" / "data" / "golden_runs.json"
RUNS = {"warehouse_large": 150, "office": 60}
"""World -> steps digested (``office``: a generated 2,000 m² office)."""
PORTABLE_FLOATS = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
                   "OPENCV_CPU_DISABLE": ",".join(("AVX512F", "AVX512-COMMON", "AVX512-SKX", "AVX512-CLX", "AVX512-ICL",
                                                   "AVX512-KNL", "AVX512-KNM", "AVX512-CNL"))}
"""Environment of ``portable_digests``: NumPy and OpenCV without their AVX-512 paths (read when each is imported)."""
REPO = Path(__file__).resolve().parents[2]


def _canonical(msg: Message) -> Any:
    data = msg.model_dump(mode="json")
    if isinstance(msg, Decision):
        data.pop("latency_ms", None)
    if isinstance(msg, MapUpdate):
        data["places"] = sorted(data["places"], key=lambda p: p["place_id"])
        data["edges"] = sorted(data["edges"], key=lambda e: (e["from_place_id"], e["action"], e["to_place_id"]))
    return data


def digests(world: str, steps: int) -> list[str]:
    """One digest per step of an exploration of ``world`` (seed 0, first start)."""
    out: list[str] = []
    kept: list[Message] = []
    drive = ExploreDrive(bench_world(world), seed=0, on_messages=kept.extend, planner_config=PlannerConfig(seed=0))
    for _ in range(steps):
        if drive.done:
            break
        kept.clear()
        drive.step()
        wanted = [_canonical(m) for m in kept if isinstance(m, MapUpdate | BeliefState | Decision)]
        out.append(hashlib.sha256(json.dumps(wanted, sort_keys=True).encode()).hexdigest()[:16])
    return out


def portable_digests(world: str, steps: int, *, timeout_s: float = 850.0) -> list[str]:
    """``digests`` computed in a fresh interpreter with ``PORTABLE_FLOATS`` set, so the same on every x86-64 CPU."""
    proc = subprocess.run([sys.executable, "-m", "tests.unit.golden_runs", "--digest", world, str(steps)],
                          cwd=REPO, env={**os.environ, **PORTABLE_FLOATS}, capture_output=True, text=True,
                          timeout=timeout_s, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"digests of {world} failed: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout)


def main(argv: list[str] | None = None) -> int:
    """Write the digests of every run of ``RUNS`` into ``GOLDEN`` (``--digest WORLD STEPS``: print one run's)."""
    args = sys.argv[1:] if argv is None else argv
    if args[:1] == ["--digest"] and len(args) == 3:
        sys.stdout.write(json.dumps(digests(args[1], int(args[2]))) + "\n")
        return 0
    data = {world: portable_digests(world, steps) for world, steps in RUNS.items()}
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(json.dumps(data, indent=1) + "\n")
    sys.stdout.write(f"wrote {GOLDEN}: {', '.join(f'{w} {len(d)} steps' for w, d in data.items())}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
