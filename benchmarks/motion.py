"""``cogmap bench motion``: the controller core driving the simulator core, in-process, tick by tick.

Targets: ``reached_fraction >= 0.95`` and ``collisions == 0`` over 20 random reachable targets 0.5 to
3 m away in ``warehouse_small``.

Each trial builds a fresh ``services.simulator.core.Simulator`` at a random start and runs one
``MoveTo`` through ``services.motion.controller`` exactly as the service does (one ``step`` per
tick on the tick's ``LaserScan`` and ``Odometry``, the returned ``Twist`` goes to ``sim.step``),
with no bus.

How trials are drawn (seeded, reproducible):

- The *inflated grid* is the set of free low-band cells whose clearance (distance to the nearest
  solid cell) is at least ``--clearance`` (0.3 m: robot radius 0.22 m plus margin). Its 8-connected
  components are labelled with ``scipy.ndimage.label``; the largest one is the reachable area.
- A start is a cell of that component with clearance of at least 0.4 m, with a random heading.
- A target is a cell of the same component (so a collision-free path to it exists for a disc of
  radius ``--clearance``) whose straight-line distance from the start is in [0.5, 3.0] m.
- The believed frame is the odometry frame at the start (as at the first observation), so the
  waypoint is the target's offset from the true start rotated into the odom frame; odometry drift
  during the move therefore shows in ``true_error_m`` and is not corrected.

``collisions`` counts the ticks in which the simulator saw the robot touch geometry
(``TruthState.contacts``). The geodesic path length on the inflated grid (8-connected Dijkstra) is
reported per trial as context (``path_ratio`` = path length / straight-line distance).
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import sys
import time
from collections import Counter
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from scipy import ndimage

from schemas.base import Point2D, Pose2D
from schemas.planner import MoveTo
from services.motion import controller
from services.motion.config import ControllerConfig
from services.simulator.core import Simulator
from worlds.maps import World, load_world

START_CLEARANCE_M = 0.4
MIN_TARGET_M = 0.5
MAX_TARGET_M = 3.0


def reachable_component(world: World, clearance_m: float) -> np.ndarray:
    """Cells of the largest 8-connected component of the inflated free grid (bool, image orientation)."""
    passable = world.free & (world.clearance >= clearance_m)
    labels, count = cast(tuple[np.ndarray, int], ndimage.label(passable, structure=np.ones((3, 3), dtype=int)))
    if count == 0:
        return np.zeros_like(passable)
    sizes = ndimage.sum_labels(passable, labels, index=np.arange(1, count + 1))
    return labels == (1 + int(np.argmax(sizes)))


def geodesic_m(component: np.ndarray, start: tuple[int, int], goal: tuple[int, int], res_m: float) -> float:
    """8-connected Dijkstra path length between two cells of ``component``, m (inf if none)."""
    rows, cols = component.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    steps = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    while heap:
        d, cell = heapq.heappop(heap)
        if cell == goal:
            return d * res_m
        if d > dist.get(cell, math.inf):
            continue
        r, c = cell
        for dr, dc, cost in steps:
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols and component[nr, nc]:
                nd = d + cost
                if nd < dist.get((nr, nc), math.inf):
                    dist[(nr, nc)] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    return math.inf


def draw_trial(world: World, component: np.ndarray, rng: np.random.Generator,
               ) -> tuple[tuple[float, float, float], tuple[float, float], float]:
    """A start pose, a target point (world frame) and the geodesic path length between them."""
    starts = np.argwhere(component & (world.clearance >= START_CLEARANCE_M))
    cells = np.argwhere(component)
    centres = np.array([world.cell_center(int(r), int(c)) for r, c in cells])
    while True:
        sr, sc = starts[rng.integers(len(starts))]
        sx, sy = world.cell_center(int(sr), int(sc))
        d = np.hypot(centres[:, 0] - sx, centres[:, 1] - sy)
        options = np.flatnonzero((d >= MIN_TARGET_M) & (d <= MAX_TARGET_M))
        if options.size:
            k = int(options[rng.integers(options.size)])
            tr, tc = cells[k]
            path = geodesic_m(component, (int(sr), int(sc)), (int(tr), int(tc)), world.resolution_m)
            yaw = float(rng.uniform(-math.pi, math.pi))
            return (sx, sy, yaw), (float(centres[k, 0]), float(centres[k, 1])), path


def run_trial(world: World, start: tuple[float, float, float], target: tuple[float, float], *, seed: int,
              config: ControllerConfig, tolerance_m: float, timeout_s: float) -> dict[str, Any]:
    """Drive one MoveTo to its end; returns the trial record."""
    sim = Simulator(world, start=start, seed=seed)
    ox, oy, oyaw = sim.odom_pose
    tx, ty, tyaw = sim.true_pose
    rot = oyaw - tyaw
    dx, dy = target[0] - tx, target[1] - ty
    waypoint = (ox + math.cos(rot) * dx - math.sin(rot) * dy, oy + math.sin(rot) * dx + math.cos(rot) * dy)
    move = MoveTo(goal_id=1, waypoints=[Point2D(x_m=waypoint[0], y_m=waypoint[1])],
                  believed_start=Pose2D(x_m=ox, y_m=oy, yaw_rad=oyaw), tolerance_m=tolerance_m,
                  timeout_s=timeout_s)
    state, _ = controller.start_goal(controller.initial_state(), move, sim.odometry_message(), config=config)
    contacts0 = sim.truth_message().contacts
    result = None
    ticks = 0
    max_ticks = math.ceil(timeout_s / config.control_period_s) + 10
    t0 = time.perf_counter()
    while ticks < max_ticks:
        out = controller.step(state, sim.scan_message(), sim.odometry_message(), config=config)
        state = out.state
        if out.result is not None:
            result = out.result
            break
        sim.step(out.twist.v_mps, out.twist.w_radps)
        ticks += 1
    wall_s = time.perf_counter() - t0
    fx, fy, _ = sim.true_pose
    return {
        "start": [round(v, 3) for v in start],
        "target": [round(v, 3) for v in target],
        "status": result.status.value if result else "unfinished",
        "failure_reason": result.failure_reason if result else "",
        "collisions": sim.truth_message().contacts - contacts0,
        "duration_s": result.duration_s if result else ticks * config.control_period_s,
        "distance_m": round(result.distance_m, 3) if result else 0.0,
        "true_error_m": round(math.hypot(fx - target[0], fy - target[1]), 3),
        "straight_m": round(math.hypot(target[0] - start[0], target[1] - start[1]), 3),
        "ticks": ticks,
        "wall_s": wall_s,
    }


def _mean(values: list[float], digits: int) -> float | None:
    return round(float(np.mean(values)), digits) if values else None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object (``--json``) or a short table."""
    parser = argparse.ArgumentParser(prog="cogmap bench motion", description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="5 targets instead of 20")
    parser.add_argument("--trials", type=int, default=None, help="number of targets (default 20, 5 with --quick)")
    parser.add_argument("--world", default="warehouse_small")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clearance", type=float, default=0.3, help="inflation of the reachability grid, m")
    parser.add_argument("--tolerance", type=float, default=0.15, help="MoveTo.tolerance_m")
    parser.add_argument("--timeout", type=float, default=60.0, help="MoveTo.timeout_s (simulated)")
    args = parser.parse_args(argv)
    trials = args.trials or (5 if args.quick else 20)
    config = ControllerConfig()
    world = load_world(args.world)
    component = reachable_component(world, args.clearance)
    rng = np.random.default_rng(args.seed)
    records = []
    t0 = time.perf_counter()
    for i in range(trials):
        start, target, path = draw_trial(world, component, rng)
        rec = run_trial(world, start, target, seed=args.seed * 1000 + i, config=config,
                        tolerance_m=args.tolerance, timeout_s=args.timeout)
        rec["path_ratio"] = round(path / max(rec["straight_m"], 1e-9), 2)
        records.append(rec)
    wall_s = time.perf_counter() - t0
    reached = [r for r in records if r["status"] == "reached"]
    total_ticks = sum(r["ticks"] for r in records)
    report: dict[str, Any] = {
        "benchmark": "motion",
        "world": args.world,
        "seed": args.seed,
        "trials": trials,
        "reached_fraction": len(reached) / trials,
        "collisions": sum(r["collisions"] for r in records),
        "targets": {"reached_fraction": ">= 0.95", "collisions": "== 0"},
        "passed": len(reached) / trials >= 0.95 and sum(r["collisions"] for r in records) == 0,
        "statuses": dict(Counter(r["status"] for r in records)),
        "mean_duration_s_reached": _mean([r["duration_s"] for r in reached], 2),
        "mean_true_error_m_reached": _mean([r["true_error_m"] for r in reached], 3),
        "mean_path_ratio": round(float(np.mean([min(r["path_ratio"], 100.0) for r in records])), 2),
        "controller_ms_per_tick": round(1000.0 * sum(r["wall_s"] for r in records) / max(total_ticks, 1), 2),
        "wall_s": round(wall_s, 1),
        "failures": [{k: r[k] for k in ("start", "target", "status", "failure_reason", "path_ratio", "collisions")}
                     for r in records if r["status"] != "reached" or r["collisions"]],
    }
    if args.json:
        sys.stdout.write(json.dumps(report) + "\n")
    else:
        for r in records:
            sys.stdout.write(f"{r['status']:10s} {r['straight_m']:5.2f} m  ratio {r['path_ratio']:5.2f}  "
                             f"{r['duration_s']:5.1f} s  contacts {r['collisions']}  {r['failure_reason']}\n")
        sys.stdout.write(json.dumps({k: v for k, v in report.items() if k != "failures"}) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
