"""Goal-picture recognition: how often the best look is where the picture was taken, and the calibration.

``cogmap bench recognition [--json] [--worlds W,...] [--goals N] [--fit]``.

The simulator core runs in-process. On each world a *route* of looks is laid: the places where
an exploration took its panoramas (``--from RUN,...``: ``cogmap explore`` folders, their world
and ``observation_points``), or free poses about ``--spacing`` apart (clearance >= 0.3 m), each
with a random heading;
at each the benchmark computes what perception logs (``PerceptionHandler``): the grey and the
colour panorama of the rig, aligned with the odometry yaw (``services.perception.looks``). Goal
pictures are rendered at random reachable poses with random headings, half within 1 m of a look
(``near``) and half anywhere, each as a front camera image and as the rig's panorama, and matched
against the log as perception matches a ``ViewQuery``.

A candidate is *correct* when its look was taken within 1 m of the picture. Reported per kind:
``top1_within_1m`` (near and anywhere), ``top1_within_2m``, and the calibration: a logistic
``p = 1 / (1 + exp(-(a + b * score + c * gap)))`` fitted (iteratively reweighted least squares) to
every candidate's colour score, its gap (``looks.gaps``) and correctness, with the area under its
ROC curve, its reliability table (predicted against observed in bins of p) and, at each
acceptance threshold of the configured calibration, the share of pictures whose best candidate
passes it, the share of those within 1 m and the share wrong by more than 2 m (a false reach if
the planner stopped there). ``--fit`` prints the ``[looks]`` lines to put in the perception configuration.

Targets: top-1 within 1 m of near pictures >= 0.8 (front) and 0.9 (panorama).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.report import load_record
from schemas.geometry import wrap_angle
from services.perception.config import PerceptionConfig
from services.perception.looks import GoalPicture, LookLog
from services.perception.panorama import (
    PinholeCamera,
    default_vertical_extent,
    project_rig,
    project_rig_lab,
    project_single_lab,
)
from services.simulator.core import Simulator

THRESHOLDS = (0.5, 0.7, 0.8, 0.9, 0.95)
TARGETS = {"front_top1_near": 0.8, "panorama_top1_near": 0.9}


def free_pose(world, rng: np.random.Generator, *, around: tuple[float, float] | None = None,
              within_m: float = 1.0, clearance_m: float = 0.3) -> tuple[float, float, float]:
    """A random free pose with ``clearance_m`` (within ``within_m`` of ``around`` if given) and heading."""
    x0, y0, x1, y1 = world.extent
    for _ in range(100_000):
        if around is None:
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        else:
            a, d = rng.uniform(0, 2 * math.pi), within_m * math.sqrt(rng.uniform())
            x, y = around[0] + d * math.cos(a), around[1] + d * math.sin(a)
        if world.is_free(x, y) and world.clearance_m(x, y) >= clearance_m:
            return float(x), float(y), float(rng.uniform(-math.pi, math.pi))
    raise RuntimeError("no free pose found")


def route(world, spacing_m: float, rng: np.random.Generator) -> list[tuple[float, float]]:
    """Free lattice points ``spacing_m`` apart, jittered (where an exploration would have looked)."""
    x0, y0, x1, y1 = world.extent
    out = []
    for y in np.arange(y0 + spacing_m / 2, y1, spacing_m):
        for x in np.arange(x0 + spacing_m / 2, x1, spacing_m):
            px, py = x + rng.uniform(-0.2, 0.2) * spacing_m, y + rng.uniform(-0.2, 0.2) * spacing_m
            if world.is_free(px, py) and world.clearance_m(px, py) >= 0.3:
                out.append((float(px), float(py)))
    return out


def fit_logistic(features: np.ndarray, labels: np.ndarray, *, iterations: int = 100) -> list[float]:
    """``[a, b, ...]`` of ``p = 1 / (1 + exp(-(a + b f1 + ...)))`` by iteratively reweighted least squares.

    Args:
        features: Shape (n, k).
        labels: Shape (n,), 0 or 1.
        iterations: Newton steps at most (ridge 1e-3).
    """
    x = np.column_stack([np.ones(len(features)), features])
    w = np.zeros(x.shape[1])
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(x @ w, -50, 50)))
        r = np.maximum(p * (1 - p), 1e-9)
        hessian = x.T @ (x * r[:, None]) + 1e-3 * np.eye(len(w))
        step = np.linalg.solve(hessian, x.T @ (labels - p) - 1e-3 * w)
        w += step
        if np.abs(step).max() < 1e-8:
            break
    return [float(v) for v in w]


class Rig:
    """What perception computes from the simulator's cameras at a pose."""

    def __init__(self, sim: Simulator, config: PerceptionConfig):
        self.sim = sim
        self.config = config
        self.cameras = [PinholeCamera.from_camera_image(c) for c in sim.camera_frames().cameras]
        self.extent = config.panorama.model_copy(update={"vertical_half_extent": default_vertical_extent(self.cameras)})

    def look(self, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """The grey and colour panoramas of a look (aligned with the true yaw: odometry without error)."""
        self.sim.teleport(x, y, yaw)
        images = self.sim.camera_images()
        pano = self.config.panorama
        return (project_rig(images, self.cameras, config=pano, yaw_rad=yaw),
                project_rig_lab(images, self.cameras, config=pano, yaw_rad=yaw))

    def pictures(self, x: float, y: float, yaw: float) -> dict[str, GoalPicture]:
        """The front and panorama goal pictures at a pose, on the canvas (heading unknown)."""
        self.sim.teleport(x, y, yaw)
        images = self.sim.camera_images()
        front = min(range(len(images)), key=lambda i: abs(wrap_angle(self.cameras[i].yaw_rad)))
        grey, lab = project_single_lab(images[front], self.cameras[front], config=self.extent)
        pano = self.config.panorama
        return {"front": GoalPicture(grey, lab, is_panorama=False),
                "panorama": GoalPicture(project_rig(images, self.cameras, config=pano),
                                        project_rig_lab(images, self.cameras, config=pano), is_panorama=True)}


def measure_world(world_name: str, *, goals: int, spacing_m: float, seed: int, config: PerceptionConfig,
                  points: list[tuple[float, float]] | None = None) -> dict[str, list[dict[str, Any]]]:
    """Every picture's candidates on one world: ``{kind: [{band, candidates: [(score, gap, p, dist_m)]}]}``.

    ``points``: where the looks are (default: a lattice ``spacing_m`` apart).
    """
    rng = np.random.default_rng(seed)
    sim = Simulator.from_world(world_name, seed=seed)
    rig = Rig(sim, config)
    points = points if points is not None else route(sim.world, spacing_m, rng)
    log = LookLog(config.looks, config.views, height_px=config.panorama.height_px,
                  width_px=config.panorama.width_px)
    for k, (x, y) in enumerate(points):
        grey, lab = rig.look(x, y, float(rng.uniform(-math.pi, math.pi)))
        log.add(k, grey, lab, place_id=k, xy=(x, y))
    xy = np.array(points)
    out: dict[str, list[dict[str, Any]]] = {"front": [], "panorama": []}
    for g in range(goals):
        band = "near" if g % 2 == 0 else "anywhere"
        around = tuple(xy[rng.integers(len(xy))]) if band == "near" else None
        x, y, yaw = free_pose(sim.world, rng, around=around)
        dist = np.hypot(xy[:, 0] - x, xy[:, 1] - y)
        for kind, picture in rig.pictures(x, y, yaw).items():
            matches = log.match(picture, kind=kind)
            out[kind].append({"band": band, "nearest_m": float(dist.min()),
                              "candidates": [(m.score, m.gap, m.probability, float(dist[m.index])) for m in matches]})
    return out


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Top-1 rates, the fitted calibration, its reliability and the acceptance table of one picture kind."""
    cands = [c for r in rows for c in r["candidates"]]
    features = np.array([(score, gap) for score, gap, _, _ in cands])
    labels = np.array([float(d <= 1.0) for _, _, _, d in cands])
    fitted = fit_logistic(features, labels)
    summary: dict[str, Any] = {"pictures": len(rows), "fitted_calibration": [round(v, 2) for v in fitted]}
    for band in ("near", "anywhere"):
        tops = [r["candidates"][0][3] for r in rows if r["band"] == band and r["candidates"]]
        summary[f"top1_within_1m_{band}"] = round(float(np.mean([d <= 1.0 for d in tops])), 3) if tops else None
        summary[f"top1_within_2m_{band}"] = round(float(np.mean([d <= 2.0 for d in tops])), 3) if tops else None
    p = 1.0 / (1.0 + np.exp(-(fitted[0] + features @ np.array(fitted[1:]))))
    pos, neg = p[labels == 1], p[labels == 0]
    summary["fitted_auc"] = round(float((pos[:, None] > neg[None, :]).mean()), 3) if pos.size and neg.size else None
    bins = []
    configured = np.array([c[2] for c in cands])
    for lo, hi in ((0, 0.1), (0.1, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 0.9), (0.9, 1.01)):
        sel = (configured >= lo) & (configured < hi)
        if sel.any():
            bins.append({"p": [lo, min(hi, 1.0)], "n": int(sel.sum()),
                         "predicted": round(float(configured[sel].mean()), 3),
                         "observed": round(float(labels[sel].mean()), 3)})
    summary["reliability_configured"] = bins
    accept = []
    for t in THRESHOLDS:
        passed = [r["candidates"][0][3] for r in rows if r["candidates"] and r["candidates"][0][2] >= t]
        accept.append({"threshold": t, "accepted": round(len(passed) / max(1, len(rows)), 3),
                       "within_1m": round(float(np.mean([d <= 1.0 for d in passed])), 3) if passed else None,
                       "beyond_2m": round(float(np.mean([d > 2.0 for d in passed])), 3) if passed else None})
    summary["acceptance_configured"] = accept
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cogmap bench recognition", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worlds", default="warehouse_large", help="comma-separated worlds or map yamls")
    parser.add_argument("--from", dest="runs", default="",
                        help="comma-separated cogmap explore folders: their worlds, looks where they took panoramas")
    parser.add_argument("--goals", type=int, default=60, help="pictures per world (half near, half anywhere)")
    parser.add_argument("--spacing", type=float, default=0.8, help="route spacing, metres")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fit", action="store_true", help="also print the fitted [looks] configuration lines")
    parser.add_argument("--json", action="store_true", help="print JSON (default)")
    parser.add_argument("--quick", action="store_true", help="warehouse_mini, 10 pictures")
    parser.add_argument("--dump", help="write every picture's candidates to this JSON file")
    args = parser.parse_args(argv)
    config = PerceptionConfig()
    worlds = ["warehouse_mini"] if args.quick else args.worlds.split(",")
    goals = 10 if args.quick else args.goals
    rows: dict[str, list[dict[str, Any]]] = {"front": [], "panorama": []}
    per_world = {}
    sources: list[tuple[str, str, list[tuple[float, float]] | None]] = [(w, w, None) for w in worlds]
    if args.runs:
        sources = []
        for run in args.runs.split(","):
            record = load_record(Path(run) / "state" / "harness.json")
            if record is None:
                raise SystemExit(f"cogmap bench recognition: {run} is not a cogmap explore folder")
            sources.append((f"{record.world} ({Path(run).name})", record.world, record.observation_points))
    for label, world, points in sources:
        measured = measure_world(world, goals=goals, spacing_m=args.spacing, seed=args.seed, config=config,
                                 points=points)
        per_world[label] = {kind: summarise(r) for kind, r in measured.items()}
        for kind in rows:
            rows[kind].extend(measured[kind])
    if args.dump:
        with open(args.dump, "w") as f:
            json.dump(rows, f)
    result = {"worlds": per_world,
              "pooled": {kind: summarise(r) for kind, r in rows.items()}}
    result["targets"] = TARGETS
    sys.stdout.write(json.dumps(result) + "\n")
    if args.fit:
        for kind in ("front", "panorama"):
            sys.stderr.write(f"looks.{kind}_calibration = {result['pooled'][kind]['fitted_calibration']}\n")
    return 0
