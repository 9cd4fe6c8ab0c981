"""``cogmap reach``: drive to a goal in a map explored by ``cogmap explore``.

The run starts where the exploration ended: the simulator, the belief's map and perception's views
all resume from copies of the exploration's checkpoints (the exploration folder is not changed).
The goal is a pose in the world (map) frame, a view id, or a picture (perception says which stored
view it shows; an unknown picture means explore and re-check every step). The planner says when
the goal is reached; the report gives ``success``, ``path_m`` (distance driven), ``shortest_m``
(shortest collision-free path on the true map, for pose goals or with ``--goal-true``) and their ratio.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2

from evaluation.explore import build_compose, composition, parse_pose
from evaluation.harness import Harness, Limits, ProgressDisplay
from evaluation.paths import shortest_path_m
from evaluation.preflight import world_of
from evaluation.report import RunRecord, load_record, write_decisions
from runtime.files import write_json_atomic
from schemas.base import Image, Point2D
from schemas.errors import ConfigError
from schemas.mission import MissionKind
from worlds.maps import load_world

SUCCESS_RADIUS_M = 0.5


def world_to_believed(start: tuple[float, float, float], x_m: float, y_m: float) -> tuple[float, float]:
    """A world point in the believed frame of a run that started at ``start`` (world pose)."""
    sx, sy, syaw = start
    dx, dy = x_m - sx, y_m - sy
    c, s = math.cos(syaw), math.sin(syaw)
    return c * dx + s * dy, -s * dx + c * dy


def image_message(path: Path) -> Image:
    """A PNG/JPEG file as a ``bgr8`` image message.

    Raises:
        ConfigError: the file cannot be read as an image.
    """
    pixels = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if pixels is None:
        raise ConfigError(f"--goal-image {path}: not a readable image")
    h, w = pixels.shape[:2]
    return Image(width_px=w, height_px=h, encoding="bgr8", data=pixels.tobytes())


def run_reach(source: Path, out: Path, *, goal_pose: tuple[float, float] | None = None,
              goal_view: int | None = None, goal_image: Path | None = None,
              goal_true: tuple[float, float] | None = None, max_wall_s: float = 300.0,
              max_distance_m: float = 200.0, max_steps: int = 400, show_progress: bool = False) -> dict[str, Any]:
    """Reach one goal from the end of the exploration in ``source``; write ``out/reach.json``.

    Raises:
        ConfigError: ``source`` is not an exploration folder, or the goal is missing or malformed.
    """
    explored = load_record(source / "state" / "harness.json")
    if explored is None or not (source / "metrics.json").exists():
        raise ConfigError(f"--from {source}: not the folder of a finished 'cogmap explore' run")
    if sum(g is not None for g in (goal_pose, goal_view, goal_image)) != 1:
        raise ConfigError("give exactly one of --goal-pose, --goal-view, --goal-image")
    metrics = json.loads((source / "metrics.json").read_text())
    if out.resolve() == source.resolve():
        raise ConfigError("--out must differ from --from: the exploration is kept as it was")
    if (out / "state").exists():
        shutil.rmtree(out / "state")
    out.mkdir(parents=True, exist_ok=True)
    shutil.copytree(source / "state", out / "state", ignore=shutil.ignore_patterns("harness.json*"))
    args = argparse.Namespace(world=metrics["world"], map=None, seed=metrics.get("seed", 0), start=None,
                              start_index=metrics.get("start_index", 0), planner="aif",
                              scenario=Path(metrics["scenario"]) if metrics.get("scenario") else None, set=[],
                              compose="sim")
    compose = build_compose(args, out, name=f"reach-{out.name}")
    world = load_world(world_of(compose))
    fields: dict[str, Any] = {"exploration_weight": 0.0}
    target_true = goal_true
    if goal_pose is not None:
        bx, by = world_to_believed(explored.start_pose, *goal_pose)
        fields["goal_believed"] = Point2D(x_m=bx, y_m=by)
        target_true = goal_pose
    elif goal_view is not None:
        fields["goal_view_id"] = goal_view
    else:
        assert goal_image is not None
        fields["goal_image"] = image_message(goal_image)
    record = RunRecord(world=world.name, start_pose=explored.start_pose, last_mission_id=explored.last_mission_id)
    limits = Limits(max_steps=max_steps, max_distance_m=1e9, max_wall_s=max_wall_s)
    display = ProgressDisplay("reach") if show_progress else None
    try:
        with composition(compose, out) as (_supervisor, bus):
            harness = Harness(bus, record, limits=limits, progress=display)
            harness.resumed = True  # keep the exploration's start pose: it defines the believed frame
            start_truth = None

            def limit_distance(h: Harness) -> None:
                nonlocal start_truth
                if h.truth is not None and start_truth is None:
                    start_truth = h.truth
                if start_truth is not None and h.truth is not None and \
                        h.truth.distance_m - start_truth.distance_m > max_distance_m:
                    h.done_reason = "max_distance_m"

            harness.on_tick = limit_distance
            harness.run(MissionKind.REACH, **fields)
            harness.close()
    finally:
        if display is not None:
            display.close()
    first, last = record.truth[0], record.truth[-1]
    start_xy, final_xy = (first.x_m, first.y_m), (last.x_m, last.y_m)
    path_m = last.distance_m - first.distance_m
    result: dict[str, Any] = {
        "planner_says_reached": record.finished == "complete", "finished": record.finished,
        "path_m": round(path_m, 3), "steps": record.steps, "interventions": record.interventions,
        "wall_s": round(record.wall_s, 2), "start_true": [round(v, 3) for v in start_xy],
        "final_true": [round(v, 3) for v in final_xy], "goal": {"pose": goal_pose, "view": goal_view,
                                                               "image": str(goal_image) if goal_image else None},
    }
    if target_true is not None:
        shortest = shortest_path_m(world, start_xy, target_true)
        error = math.dist(final_xy, target_true)
        result.update({
            "goal_true": list(target_true), "final_error_m": round(error, 3),
            "shortest_m": round(shortest, 3) if math.isfinite(shortest) else None,
            "path_ratio": round(path_m / shortest, 3) if math.isfinite(shortest) and shortest > 0.3 else None,
            "success": record.finished == "complete" and error <= SUCCESS_RADIUS_M,
        })
    else:
        result["success"] = record.finished == "complete"
    write_decisions(out / "decisions.csv", record)
    write_json_atomic(out / "reach.json", result)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap reach``."""
    parser = argparse.ArgumentParser(prog="cogmap reach", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--from", dest="source", type=Path, required=True, help="folder of a cogmap explore run")
    goal = parser.add_mutually_exclusive_group(required=True)
    goal.add_argument("--goal-pose", type=parse_pose, metavar="X,Y", help="goal in the world (map) frame, metres")
    goal.add_argument("--goal-image", type=Path, metavar="PNG", help="a picture of the goal place")
    goal.add_argument("--goal-view", type=int, metavar="ID", help="a view id of the explored map")
    parser.add_argument("--goal-true", type=parse_pose, metavar="X,Y",
                        help="where an image goal really is (world frame), to measure success and path ratio")
    parser.add_argument("--out", type=Path, help="report folder (default FROM/reach)")
    parser.add_argument("--max-wall-s", type=float, default=300.0)
    parser.add_argument("--max-distance", type=float, default=200.0, metavar="M")
    parser.add_argument("--json", action="store_true", help="print reach.json to stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        result = run_reach(args.source, args.out or args.source / "reach",
                           goal_pose=args.goal_pose[:2] if args.goal_pose else None, goal_view=args.goal_view,
                           goal_image=args.goal_image, goal_true=args.goal_true[:2] if args.goal_true else None,
                           max_wall_s=args.max_wall_s, max_distance_m=args.max_distance,
                           show_progress=not args.quiet)
    except ConfigError as exc:
        sys.stderr.write(f"cogmap reach: {exc}\n")
        return 2
    if args.json:
        sys.stdout.write(json.dumps(result, indent=1) + "\n")
    else:
        sys.stderr.write(f"{'reached' if result['success'] else 'not reached'}: {result['path_m']:.1f} m driven"
                         + (f", shortest {result['shortest_m']:.1f} m" if result.get("shortest_m") else "") + "\n")
    return 0 if result["success"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
