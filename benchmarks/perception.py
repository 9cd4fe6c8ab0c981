"""Perception benchmark: place recognition on a warehouse route, and match time at 1,000 views.

``python -m benchmarks.perception [--json] [--quick]`` (or ``cogmap bench perception``).

(a) Place recognition. The simulator core runs in-process on ``warehouse_large``. A route is a
lattice of free poses ``--spacing`` apart (clearance >= 0.35 m) in boustrophedon order. Pass 1
visits every pose with a random heading and lets the view memory ``observe`` it (new view or
match). Pass 2 revisits every pose with another random heading, a random offset of up to
``--offset`` metres and an odometry yaw error of up to ``--yaw-noise`` radians. At every pose the
benchmark computes what the service computes (``PerceptionHandler``): the panorama of the
simulator's camera frames (``panorama_from_frames``) and the range profile of its lidar scan
(``scan_range_profile``, noise included), both aligned with the same erroneous odometry yaw.

A match is correct when the matched view was created within the influence radius (0.5 m) of
the true position. ``precision`` = correct / all matches: every pass-1 re-match (route poses are
about a spacing apart, so with the default 1 m any pass-1 match is a false positive) and every
pass-2 match, including visits that have no view within 0.5 m (when pass 1 aliased that pose away,
anything matched there is wrong). ``recall`` = correct pass-2 matches / pass-2 visits that have a
view within 0.5 m. ``pass2_missed_range_check`` counts the missed visits whose best SSIM was above
the threshold (the range check refused them); the other misses are below the SSIM threshold.
``--range-threshold 0`` gives the appearance-only memory (precision 0.50, recall 0.83 at seed 0).

(b) ``match_ms_p50_1000_views``: median wall time of ``ViewMemory.match`` (with its range profile)
against 1,000 stored views (the route's panoramas and profiles, padded with rolled and noised
copies: pixels +-20 grey levels, ranges 1 cm).

Targets: precision >= 0.9, recall >= 0.7, match_ms_p50_1000_views <= 5.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence

import numpy as np

from services.perception.config import PanoramaConfig, ViewMemoryConfig
from services.perception.panorama import panorama_from_frames
from services.perception.profiles import scan_range_profile
from services.perception.views import ViewMemory

INFLUENCE_RADIUS_M = 0.5
TARGETS = {"precision": 0.9, "recall": 0.7, "match_ms_p50_1000_views": 5.0}


def _route(world, spacing_m: float, clearance_m: float, rng: np.random.Generator) -> list[tuple[float, float]]:
    x0, y0, x1, y1 = world.extent
    xs = np.arange(x0 + spacing_m / 2, x1, spacing_m)
    ys = np.arange(y0 + spacing_m / 2, y1, spacing_m)
    jitter = 0.15 * spacing_m
    route = []
    for j, y in enumerate(ys):
        row = []
        for x in xs:
            # Jitter breaks the lattice's alignment with the 1 m floor tiles (a periodic texture).
            px, py = float(x + rng.uniform(-jitter, jitter)), float(y + rng.uniform(-jitter, jitter))
            if world.is_free(px, py) and world.clearance_m(px, py) >= clearance_m:
                row.append((px, py))
        route.extend(row if j % 2 == 0 else row[::-1])
    return route


def _look(sim, x: float, y: float, yaw: float, config: PanoramaConfig, yaw_error: float = 0.0
          ) -> tuple[np.ndarray, np.ndarray]:
    """What the service computes at a pose: the panorama and the range profile.

    Both come from the simulator's camera frames and lidar scan through the service's own
    functions, aligned with the same (erroneous) odometry yaw, as ``PerceptionHandler`` does.
    """
    sim.teleport(x, y, yaw, move_odometry=True)
    yaw_rad = sim.odometry_message().odom_yaw_rad + yaw_error
    pano = panorama_from_frames(sim.camera_frames(), config=config, yaw_rad=yaw_rad)
    profile = scan_range_profile(sim.scan_message(), odom_yaw_rad=yaw_rad, width_px=config.width_px)
    return pano, profile


def place_recognition(*, seed: int, spacing_m: float, offset_m: float, yaw_noise_rad: float,
                      max_poses: int | None, views: ViewMemoryConfig, panorama: PanoramaConfig) -> dict:
    """Run passes 1 and 2 on warehouse_large; returns the counts, the rates and the memory."""
    from services.simulator.core import Simulator

    sim = Simulator.from_world("warehouse_large", seed=seed)
    world = sim.world
    rng = np.random.default_rng(seed)
    route = _route(world, spacing_m, 0.35, rng)
    if max_poses is not None and len(route) > max_poses:
        route = route[:: math.ceil(len(route) / max_poses)]
    memory = ViewMemory(views, height_px=panorama.height_px, width_px=panorama.width_px)
    anchors: list[tuple[float, float]] = []
    tp = fp = 0
    pass1_aliases = 0
    pano_ms: list[float] = []
    for x, y in route:
        t0 = time.perf_counter()
        pano, profile = _look(sim, x, y, rng.uniform(-math.pi, math.pi), panorama)
        pano_ms.append((time.perf_counter() - t0) * 1000)
        result = memory.observe(pano, profile=profile)
        if result.is_new_view:
            anchors.append((x, y))
        elif math.dist(anchors[result.view_id], (x, y)) < INFLUENCE_RADIUS_M:
            tp += 1
        else:
            fp += 1
            pass1_aliases += 1
    anchor_xy = np.array(anchors)
    visits = correct = new_instead = wrong = range_rejected = 0
    for x, y in route:
        for _ in range(20):
            r, a = offset_m * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
            qx, qy = x + r * math.cos(a), y + r * math.sin(a)
            if world.is_free(qx, qy) and world.clearance_m(qx, qy) >= 0.25:
                break
        else:
            qx, qy = x, y
        yaw_error = rng.uniform(-yaw_noise_rad, yaw_noise_rad)
        pano, profile = _look(sim, qx, qy, rng.uniform(-math.pi, math.pi), panorama, yaw_error)
        has_truth = bool((np.hypot(anchor_xy[:, 0] - qx, anchor_xy[:, 1] - qy) < INFLUENCE_RADIUS_M).any())
        visits += has_truth
        result = memory.match(pano, profile=profile)
        if result.view_id < 0:
            new_instead += has_truth
            range_rejected += has_truth and result.score > views.new_view_threshold
            continue
        if math.dist(anchors[result.view_id], (qx, qy)) < INFLUENCE_RADIUS_M:
            tp += 1
            correct += 1
        else:
            fp += 1
            wrong += has_truth
    return {
        "route_poses": len(route),
        "views": len(memory),
        "true_positives": tp,
        "false_positives": fp,
        "pass1_aliases": pass1_aliases,
        "pass2_visits_with_truth": visits,
        "pass2_correct": correct,
        "pass2_missed_below_threshold": new_instead,
        "pass2_missed_range_check": range_rejected,
        "pass2_matched_wrong_place": wrong,
        "precision": tp / (tp + fp) if tp + fp else 1.0,
        "recall": correct / visits if visits else 0.0,
        "panorama_ms_p50": float(np.median(pano_ms)) if pano_ms else 0.0,
        "_memory": memory,
    }


def match_timing(memory: ViewMemory, *, n_views: int, queries: int, seed: int) -> dict:
    """Median and p99 ``match`` time against ``n_views`` stored views built from ``memory``'s."""
    rng = np.random.default_rng(seed)
    base, base_profiles = memory.panoramas(), memory.profiles()
    big = ViewMemory(memory.config, height_px=memory.height_px, width_px=memory.width_px)
    while len(big) < n_views:
        i, shift = int(rng.integers(len(base))), int(rng.integers(memory.width_px))
        noisy = np.roll(base[i], shift, axis=1).astype(np.int16)
        noisy += rng.integers(-20, 21, noisy.shape, dtype=np.int16)
        profile = np.roll(base_profiles[i], shift) + rng.normal(0.0, 0.01, memory.width_px).astype(np.float32)
        big.add(np.clip(noisy, 0, 255).astype(np.uint8), profile)
    times = []
    for i in range(queries):
        query, profile = base[i % len(base)], base_profiles[i % len(base)]
        t0 = time.perf_counter()
        big.match(query, profile=profile)
        times.append((time.perf_counter() - t0) * 1000)
    return {"match_ms_p50_1000_views": float(np.median(times)), "match_ms_p99_1000_views":
            float(np.percentile(times, 99)), "timing_views": len(big), "timing_queries": queries}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object (``--json``) or a short table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.perception",
                                     description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="a short route (~40 poses) and fewer timing queries")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--spacing", type=float, default=1.0, help="route lattice spacing, m")
    parser.add_argument("--offset", type=float, default=0.15, help="largest pass-2 position offset, m")
    parser.add_argument("--yaw-noise", type=float, default=0.05, help="largest pass-2 odometry yaw error, rad")
    parser.add_argument("--threshold", type=float, default=None, help="new-view SSIM threshold (default 0.7)")
    parser.add_argument("--range-threshold", type=float, default=None,
                        help="range-profile agreement a match needs (default 0.6; 0 = appearance alone)")
    parser.add_argument("--smoothing", type=float, default=None, help="panorama smoothing sigma, px")
    parser.add_argument("--below-horizon", type=float, default=None, help="share of panorama rows below the horizon")
    args = parser.parse_args(argv)
    view_overrides = {"new_view_threshold": args.threshold, "range_agreement_threshold": args.range_threshold}
    views = ViewMemoryConfig(**{k: v for k, v in view_overrides.items() if v is not None})
    overrides = {"smoothing_sigma_px": args.smoothing, "below_horizon_fraction": args.below_horizon}
    panorama = PanoramaConfig(**{k: v for k, v in overrides.items() if v is not None})
    t0 = time.perf_counter()
    report = place_recognition(seed=args.seed, spacing_m=args.spacing, offset_m=args.offset,
                               yaw_noise_rad=args.yaw_noise, max_poses=40 if args.quick else None,
                               views=views, panorama=panorama)
    memory = report.pop("_memory")
    report.update(match_timing(memory, n_views=1000, queries=30 if args.quick else 200, seed=args.seed))
    report.update({
        "world": "warehouse_large", "seed": args.seed, "spacing_m": args.spacing, "offset_max_m": args.offset,
        "yaw_noise_max_rad": args.yaw_noise, "new_view_threshold": views.new_view_threshold,
        "range_agreement_threshold": views.range_agreement_threshold,
        "smoothing_sigma_px": panorama.smoothing_sigma_px, "below_horizon_fraction": panorama.below_horizon_fraction,
        "influence_radius_m": INFLUENCE_RADIUS_M, "targets": TARGETS,
        "meets_targets": bool(report["precision"] >= TARGETS["precision"] and report["recall"] >= TARGETS["recall"]
                              and report["match_ms_p50_1000_views"] <= TARGETS["match_ms_p50_1000_views"]),
        "wall_s": time.perf_counter() - t0,
    })
    if args.json:
        sys.stdout.write(json.dumps(report, sort_keys=True) + "\n")
    else:
        for key in ("precision", "recall", "match_ms_p50_1000_views", "views", "route_poses", "meets_targets"):
            sys.stdout.write(f"{key:28s} {report[key]}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
