"""Digests of in-process explorations, step by step: the map deltas, belief states and decisions.

``digests(world, steps)`` runs ``benchmarks.drive.ExploreDrive`` (real lidar sweeps, the belief and
planner handlers) and hashes, per step, every field of the ``MapUpdate``, ``BeliefState`` and
``Decision`` the services published (floats exactly, latencies left out). The digests of the code
before the incremental and vectorised rewrites of issue 14 are stored in ``data/golden_runs.json``
(``python -m tests.unit.golden_runs`` writes them); a test compares today's with them, so the same
observations still give the same map and the same decisions.
"""

from __future__ import annotations

import hashlib
import json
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


def main() -> int:
    """Write the digests of every run of ``RUNS`` into ``GOLDEN``."""
    data = {world: digests(world, steps) for world, steps in RUNS.items()}
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(json.dumps(data, indent=1) + "\n")
    sys.stdout.write(f"wrote {GOLDEN}: {', '.join(f'{w} {len(d)} steps' for w, d in data.items())}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
