"""Planner decision latency on synthetic maps, default configuration.

Maps are square lattices of places 0.65 m apart (8 neighbours each, 12 sectors + STAY); each row
goes to its neighbour with p = 0.9 and is BLOCKED with p = 0.1; the outer border is BLOCKED. The
western 70 % of the places are visited; the rest are hypothetical. Each timed decision first
applies a small ``MapUpdate`` (one more place visited, two rows relearned, as the belief sends
after a step), so every derived field is recomputed, then calls ``core.decide`` at a random place,
half of the decisions exploring and half reaching a goal view in the far corner.

Prints one JSON object: ``decision_ms_p50_at_1000``, ``decision_ms_p99_at_1000``,
``decision_ms_p99_at_10000`` (and a few more). Usage: ``python -m benchmarks.planner [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

import numpy as np

from schemas.base import Pose2D
from schemas.belief import BeliefState, EdgeInfo, MapUpdate, PlaceInfo
from schemas.geometry import sector_toward
from schemas.robot import RobotBody
from services.planner.config import PlannerConfig
from services.planner.core import decide
from services.planner.graph import PlaceGraph
from services.planner.plan import Goal, PlanContext

SECTORS = 12
STEP_M = RobotBody().step_m
_DIRS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]


def _sector(dx: int, dy: int) -> int:
    return sector_toward(dx, dy, SECTORS)


def synthetic_map(side: int) -> tuple[MapUpdate, int]:
    """A ``side x side`` lattice as one ``MapUpdate`` (seq 0); returns it and the goal view id."""
    goal_view = 999
    places = []
    edges = []
    for i in range(side):
        for j in range(side):
            pid = i * side + j
            visited = i < 0.7 * side
            view = goal_view if (i, j) == (side - 1, side - 1) else ((i * 7 + j * 3) % 50 if visited else -1)
            if (i, j) == (side - 1, side - 1):
                visited = True
            places.append(PlaceInfo(place_id=pid, x_m=i * STEP_M, y_m=j * STEP_M, visited=visited, view_id=view,
                                    view_confidence=0.8 if visited else 0.0))
            for dx, dy in _DIRS:
                a = _sector(dx, dy)
                ni, nj = i + dx, j + dy
                if 0 <= ni < side and 0 <= nj < side:
                    edges.append(EdgeInfo(from_place_id=pid, action=a, to_place_id=ni * side + nj,
                                          probability=0.9, count=5.0))
                    edges.append(EdgeInfo(from_place_id=pid, action=a, to_place_id=-1, probability=0.1, count=0.5))
                else:
                    edges.append(EdgeInfo(from_place_id=pid, action=a, to_place_id=-1, probability=1.0, count=5.0))
            edges.append(EdgeInfo(from_place_id=pid, action=SECTORS, to_place_id=pid, probability=1.0, count=5.0))
    return MapUpdate(seq=0, places=places, edges=edges, action_count=SECTORS + 1), goal_view


def _delta(graph: PlaceGraph, seq: int, rng: np.random.Generator) -> MapUpdate:
    i = int(rng.integers(graph.size))
    pid = graph.place_ids[i]
    place = PlaceInfo(place_id=pid, x_m=float(graph.x_m[i]), y_m=float(graph.y_m[i]), visited=True,
                      view_id=int(rng.integers(50)), view_confidence=0.7)
    edges = []
    for a in rng.choice(SECTORS, 2, replace=False):
        row = graph.row(i, int(a))
        target = next((o for o in (row.outcomes if row else ()) if o >= 0), -1)
        if target >= 0:
            edges.append(EdgeInfo(from_place_id=pid, action=int(a), to_place_id=graph.place_ids[target],
                                  probability=0.95, count=6.0))
        edges.append(EdgeInfo(from_place_id=pid, action=int(a), to_place_id=-1,
                              probability=0.05 if target >= 0 else 1.0, count=0.3))
    return MapUpdate(seq=seq, places=[place], edges=edges, action_count=graph.action_count)


def measure(side: int, decisions: int, config: PlannerConfig) -> dict[str, float]:
    """Latency (ms) of ``decisions`` delta-then-decide steps on a ``side x side`` lattice."""
    update, goal_view = synthetic_map(side)
    graph = PlaceGraph(update.action_count)
    graph.apply_update(update)
    rng = np.random.default_rng(side)
    times: list[float] = []
    depths: list[int] = []
    for k in range(decisions):
        delta = _delta(graph, graph.seq + 1, rng)
        here = int(rng.integers(graph.size))
        goal = Goal("reach", view_id=goal_view) if k % 2 else Goal("explore")
        belief = BeliefState(seq=k, step=k, map_seq=delta.seq, current_place_id=graph.place_ids[here],
                             confidence=1.0, entropy_nats=0.0,
                             believed=Pose2D(x_m=float(graph.x_m[here]), y_m=float(graph.y_m[here])),
                             localised=True, place_count=graph.size, view_count=50)
        t0 = time.perf_counter()
        graph.apply_update(delta)
        plan = decide(PlanContext(graph, belief, goal), config)
        times.append((time.perf_counter() - t0) * 1000.0)
        if plan.diagnostics is not None and plan.diagnostics.tree_depth is not None:
            depths.append(plan.diagnostics.tree_depth)
    arr = np.asarray(times)
    return {"p50": float(np.percentile(arr, 50)), "p99": float(np.percentile(arr, 99)),
            "max": float(arr.max()), "depth_mean": float(np.mean(depths)) if depths else 0.0}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object; returns the exit code."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.planner", description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer decisions (smoke run)")
    parser.add_argument("--json", action="store_true", help="print JSON only (the default output is JSON too)")
    args = parser.parse_args(argv)
    config = PlannerConfig()
    n_small, n_large = (30, 10) if args.quick else (300, 100)
    small = measure(32, n_small, config)
    large = measure(100, n_large, config)
    result = {
        "decision_ms_p50_at_1000": round(small["p50"], 3),
        "decision_ms_p99_at_1000": round(small["p99"], 3),
        "decision_ms_p99_at_10000": round(large["p99"], 3),
        "decision_ms_p50_at_10000": round(large["p50"], 3),
        "tree_depth_mean_at_1000": round(small["depth_mean"], 2),
        "num_simulations": config.mcts.num_simulations,
        "max_depth": config.mcts.max_depth,
        "places": [32 * 32, 100 * 100],
        "decisions": [n_small, n_large],
    }
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
