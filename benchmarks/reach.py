"""``cogmap bench reach``: goals after an exploration (front image, panorama, pose), judged from the truth.

For every world it explores (``cogmap explore``, or ``--reuse DIR`` an exploration already made),
then draws ``--goals`` goal poses at random reachable spots (clearance >= 0.3 m, reachable on the
true map from where the exploration ended) with random headings: half within 1 m of a place where
a panorama was taken (``near``) and half anywhere. Each pose becomes three goals: the front camera
image rendered there, the rig's panorama rendered there (``services.simulator.pictures``, the
pictures ``cogmap sim camera`` makes) and the pose itself. The goals run one after another in one
composition resumed from the exploration's checkpoints, each from where the previous one ended
(``evaluation.goals.run_goals``), and each is judged from the truth (``evaluation.goals.judge``:
within 0.5 m of a pose, 1 m of where a picture was taken).

Per world and goal kind (and per band): ``success_rate``, ``false_reach_rate`` (the planner said
reached and the truth disagrees), ``not_found_rate``, median and p90 ``path_ratio`` (distance driven
over the shortest collision-free path on the true map, successful goals) and median
``final_error_m``. Written under ``--out``: ``results_<world>.json`` (every goal), ``summary.json``,
and ``goals_<world>_<kind>.png`` (goal poses, where each run ended and the path, like the paper's
Fig. 7).

Targets (issue 16): false_reach_rate 0 for every kind; pictures near a panorama place success >=
0.9 (front) and >= 0.95 (panorama), anywhere >= 0.8; pose goals success >= 0.95, median
path_ratio <= 1.15 and p90 <= 1.5.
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

from evaluation.charts import goals_figure, write_figure
from evaluation.explore import add_run_args, build_compose, run_exploration
from evaluation.goals import GoalKind, GoalSpec, ShortestPaths, array_image, rates, resume_from, run_goals
from evaluation.paths import grid_distances
from evaluation.pictures import PictureTruth, write_picture
from evaluation.preflight import world_of
from evaluation.report import load_record, write_decisions
from schemas.errors import ConfigError
from services.simulator.core import Simulator
from services.simulator.pictures import goal_picture
from worlds.maps import WORLD_NAMES, World, load_world

KINDS = ("front", "panorama", "pose")
TARGETS = {"false_reach_rate": 0.0, "front_near_success": 0.9, "panorama_near_success": 0.95,
           "picture_anywhere_success": 0.8, "pose_success": 0.95, "pose_path_ratio_median": 1.15,
           "pose_path_ratio_p90": 1.5}


def draw_goal_poses(world: World, observation_points: list[tuple[float, float]], end_xy: tuple[float, float],
                    count: int, rng: np.random.Generator,
                    paths: ShortestPaths) -> list[tuple[float, float, float, str]]:
    """``count`` goal poses ``(x, y, yaw, band)``: every other one within 1 m of a panorama place, the rest anywhere.

    A pose is kept when it is free with 0.3 m of clearance and reachable on the true map from
    ``end_xy`` (where the exploration ended).
    """
    reach = grid_distances(paths.free, world.cell_of(*end_xy), resolution_m=world.resolution_m)
    x0, y0, x1, y1 = world.extent
    pts = np.asarray(observation_points, dtype=np.float64).reshape(-1, 2)
    out: list[tuple[float, float, float, str]] = []
    tries = 0
    while len(out) < count and tries < 200_000:
        tries += 1
        band = "near" if len(out) % 2 == 0 and len(pts) else "anywhere"
        if band == "near":
            cx, cy = pts[rng.integers(len(pts))]
            a, d = rng.uniform(0, 2 * math.pi), math.sqrt(rng.uniform())
            x, y = cx + d * math.cos(a), cy + d * math.sin(a)
        else:
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if not world.is_free(x, y) or world.clearance_m(x, y) < 0.3:
            continue
        r, c = world.cell_of(x, y)
        if not (0 <= r < reach.shape[0] and 0 <= c < reach.shape[1]) or not math.isfinite(reach[r, c]):
            continue
        out.append((float(x), float(y), float(rng.uniform(-math.pi, math.pi)), band))
    return out


def goal_specs(world_spec: str, world: World, poses: list[tuple[float, float, float, str]], pictures_dir: Path, *,
               kinds: Sequence[str], max_steps: int, max_wall_s: float) -> list[GoalSpec]:
    """The goals, kind after kind, each kind's in pose order; pictures rendered in-process and saved with their truth.

    Kind after kind, so that no goal starts where the goal of another kind at the same pose ended.
    """
    sim = Simulator.from_world(world_spec, seed=0)
    specs = []
    for kind in kinds:
        for k, (x, y, yaw, band) in enumerate(poses):
            sim.teleport(x, y, yaw)
            limits = {"max_steps": max_steps, "max_distance_m": 120.0, "max_wall_s": max_wall_s, "label": band}
            extra = {"goal_index": k, "goal_yaw_rad": round(yaw, 3)}
            if kind == "pose":
                specs.append(GoalSpec("pose", true_xy=(x, y), pose_xy=(x, y), extra=extra, **limits))
                continue
            image = goal_picture(sim, view=kind)
            path = pictures_dir / f"goal{k:02d}_{kind}.png"
            write_picture(path, image, PictureTruth(world.name, round(x, 4), round(y, 4), round(yaw, 4), kind))
            picture_kind: GoalKind = "front" if kind == "front" else "panorama"
            specs.append(GoalSpec(picture_kind, true_xy=(x, y), image=array_image(image), source=str(path),
                                  extra=extra, **limits))
    return specs


def summary_of(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates per kind, overall and per band."""
    out: dict[str, Any] = {}
    for kind in KINDS:
        mine = [r for r in results if r.get("kind") == kind]
        if not mine:
            continue
        out[kind] = {"all": rates(mine), **{band: rates([r for r in mine if r.get("label") == band])
                                            for band in ("near", "anywhere")}}
    return out


def bench_world(world_name: str, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Explore one world (or reuse an exploration), draw the goals, run them; the results of every goal."""
    explore_dir = Path(args.reuse) / world_name if args.reuse else out / world_name / "explore"
    if not args.reuse:
        run_args = argparse.Namespace(**{**vars(args), "world": world_name, "map": None, "start": None})
        sys.stderr.write(f"bench reach: exploring {world_name}\n")
        run_exploration(run_args, explore_dir, show_progress=False)
    record = load_record(explore_dir / "state" / "harness.json")
    if record is None or not record.truth:
        raise ConfigError(f"{explore_dir}: no exploration record")
    metrics = json.loads((explore_dir / "metrics.json").read_text())
    goal_dir = out / world_name / "goals"
    explored = resume_from(explore_dir, goal_dir)
    compose_args = argparse.Namespace(world=metrics["world"], map=None, seed=metrics.get("seed", 0), start=None,
                                      start_index=metrics.get("start_index", 0), planner="aif",
                                      rig=metrics.get("rig"), scenario=None, set=[], compose="sim")
    compose = build_compose(compose_args, goal_dir, name=f"bench-reach-{world_name}")
    world_spec = world_of(compose)
    world = load_world(world_spec)
    paths = ShortestPaths(world)
    rng = np.random.default_rng(args.seed)
    end = record.truth[-1]
    poses = draw_goal_poses(world, record.observation_points, (end.x_m, end.y_m), args.goals, rng, paths)
    specs = goal_specs(world_spec, world, poses, goal_dir / "pictures", kinds=args.kinds.split(","),
                       max_steps=args.max_goal_steps, max_wall_s=args.max_goal_wall_s)
    sys.stderr.write(f"bench reach: {world_name}: {len(specs)} goals ({len(poses)} poses)\n")

    def show(result: dict[str, Any]) -> None:
        sys.stderr.write(f"  {result['kind']:8s} {result['label']:8s} {result['outcome']:12s} "
                         f"error {result.get('final_error_m')} m, path {result.get('path_m')} m, "
                         f"ratio {result.get('path_ratio')}, {result['steps']} steps\n")

    results, record = run_goals(compose, goal_dir, specs, explored=explored, world=world, on_result=show)
    write_decisions(goal_dir / "decisions.csv", record)
    (out / f"results_{world_name}.json").write_text(json.dumps(results, indent=1) + "\n")
    for kind in args.kinds.split(","):
        mine = [r for r in results if r.get("kind") == kind]
        if mine:
            reached = sum(bool(r.get("success")) for r in mine)
            figure = goals_figure(world, mine, title=f"{world_name}: {kind} goals after exploration ({reached} of "
                                  f"{len(mine)} reached, {sum(bool(r.get('false_reach')) for r in mine)} false)")
            write_figure(out / f"goals_{world_name}_{kind}.png", figure)
    return {"exploration": {k: metrics.get(k) for k in ("coverage_fraction", "distance_m", "views", "steps")},
            "goals": summary_of(results)}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cogmap bench reach", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.add_argument("--worlds", default=",".join(w for w in WORLD_NAMES if w != "aws_small_warehouse_slam"),
                        help="comma-separated shipped worlds (default: every shipped world but the SLAM copy)")
    parser.add_argument("--goals", type=int, default=20, help="goal poses per world (each: front, panorama, pose)")
    parser.add_argument("--kinds", default=",".join(KINDS), help="goal kinds: front, panorama, pose")
    parser.add_argument("--max-goal-steps", type=int, default=100, help="decisions allowed per goal")
    parser.add_argument("--max-goal-wall-s", type=float, default=180.0, help="wall time allowed per goal")
    parser.add_argument("--reuse", type=Path, metavar="DIR",
                        help="use the explorations in DIR/<world>/ (a cogmap explore folder each) instead of exploring")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_reach"), help="output folder")
    parser.add_argument("--json", action="store_true", help="print the summary JSON (default)")
    parser.add_argument("--quick", action="store_true", help="warehouse_mini, 2 goal poses, short limits (tests)")
    args = parser.parse_args(argv)
    if args.quick:
        args.worlds, args.goals, args.max_goal_steps, args.max_goal_wall_s = "warehouse_mini", 2, 40, 90.0
        args.max_steps, args.max_wall_s = min(args.max_steps, 60), min(args.max_wall_s, 200.0)
    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {}
    for world in args.worlds.split(","):
        try:
            summary[world] = bench_world(world, args, args.out)
        except ConfigError as exc:
            sys.stderr.write(f"bench reach: {world}: {exc}\n")
            summary[world] = {"error": str(exc)}
    summary["targets"] = TARGETS
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    sys.stdout.write(json.dumps(summary) + "\n")
    return 0
