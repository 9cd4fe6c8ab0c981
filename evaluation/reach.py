"""``cogmap reach``: drive to a goal in a map explored by ``cogmap explore``.

The run starts where the exploration ended: the simulator, the belief's map and perception's views
all resume from copies of the exploration's checkpoints (the exploration folder is not changed).
The goal is a pose in the world (map) frame, a view id, or a picture (perception says which stored
views it may show; an unknown picture means explore and re-check every step).

The planner says when it believes the goal reached (``planner_says_reached``); ``success`` is judged
from the truth (``evaluation.goals.judge``): the final true position within the goal's tolerance
(0.5 m of a pose, 1 m of where a picture was taken) of where the goal really is. A picture made by
``cogmap sim camera`` carries its pose in its PNG metadata; for any other picture give
``--goal-true``, else ``success`` is null (unknown). A claim the truth contradicts is a
``false_reach``; ``not_found`` means the planner explored everything without finding the goal.
The report also gives ``path_m`` (distance driven), ``shortest_m`` (shortest collision-free path on
the true map) and their ratio. Exit status: 0 reached, 1 not reached, 3 unknown, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from evaluation.explore import build_compose, parse_pose
from evaluation.goals import GoalSpec, image_message, resume_from, run_goals, world_to_believed
from evaluation.pictures import read_truth
from evaluation.preflight import world_of
from evaluation.progress import ProgressDisplay
from evaluation.report import write_decisions
from runtime.files import write_json_atomic
from schemas.errors import ConfigError
from worlds.maps import load_world

__all__ = ["goal_spec", "image_message", "main", "run_reach", "world_to_believed"]

def goal_spec(*, goal_pose: tuple[float, float] | None, goal_view: int | None, goal_image: Path | None,
              goal_true: tuple[float, float] | None, world: str, max_steps: int, max_distance_m: float,
              max_wall_s: float, tolerance_m: float | None = None) -> GoalSpec:
    """The one goal of ``cogmap reach``; a picture's truth comes from its PNG metadata (``evaluation.pictures``).

    Raises:
        ConfigError: not exactly one goal, an unreadable picture, or a picture of another world.
    """
    if sum(g is not None for g in (goal_pose, goal_view, goal_image)) != 1:
        raise ConfigError("give exactly one of --goal-pose, --goal-view, --goal-image")
    limits: dict[str, Any] = {"max_steps": max_steps, "max_distance_m": max_distance_m, "max_wall_s": max_wall_s,
                              "tolerance_m": tolerance_m}
    if goal_pose is not None:
        return GoalSpec("pose", true_xy=goal_pose, pose_xy=goal_pose, **limits)
    if goal_view is not None:
        return GoalSpec("view", true_xy=goal_true, view_id=goal_view, **limits)
    assert goal_image is not None
    image = image_message(goal_image)
    truth = read_truth(goal_image)
    true_xy = goal_true
    if truth is not None:
        if Path(truth.world).stem != Path(world).stem:
            raise ConfigError(f"--goal-image {goal_image} was taken in {truth.world}, the exploration is of {world}")
        true_xy = goal_true or truth.xy
    kind = "panorama" if (truth.camera == "panorama" if truth else image.width_px >= 3 * image.height_px) else "front"
    return GoalSpec(kind, true_xy=true_xy, image=image, source=str(goal_image),
                    extra={"picture_truth": asdict(truth) if truth else None}, **limits)


def run_reach(source: Path, out: Path, *, goal_pose: tuple[float, float] | None = None,
              goal_view: int | None = None, goal_image: Path | None = None,
              goal_true: tuple[float, float] | None = None, max_wall_s: float = 300.0,
              max_distance_m: float = 200.0, max_steps: int = 400, tolerance_m: float | None = None,
              show_progress: bool = False) -> dict[str, Any]:
    """Reach one goal from the end of the exploration in ``source``; write ``out/reach.json``.

    Raises:
        ConfigError: ``source`` is not an exploration folder, or the goal is missing or malformed.
    """
    if sum(g is not None for g in (goal_pose, goal_view, goal_image)) != 1:
        raise ConfigError("give exactly one of --goal-pose, --goal-view, --goal-image")
    explored = resume_from(source, out)
    metrics = json.loads((source / "metrics.json").read_text())
    args = argparse.Namespace(world=metrics["world"], map=None, seed=metrics.get("seed", 0), start=None,
                              start_index=metrics.get("start_index", 0), planner="aif", rig=metrics.get("rig"),
                              scenario=Path(metrics["scenario"]) if metrics.get("scenario") else None, set=[],
                              compose="sim")
    compose = build_compose(args, out, name=f"reach-{out.name}")
    world = load_world(world_of(compose))
    spec = goal_spec(goal_pose=goal_pose, goal_view=goal_view, goal_image=goal_image, goal_true=goal_true,
                     world=world.name, max_steps=max_steps, max_distance_m=max_distance_m, max_wall_s=max_wall_s,
                     tolerance_m=tolerance_m)
    display = ProgressDisplay("reach") if show_progress else None
    try:
        results, record = run_goals(compose, out, [spec], explored=explored, world=world, progress=display)
    finally:
        if display is not None:
            display.close()
    result = results[0]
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
    parser.add_argument("--tolerance", type=float, metavar="M",
                        help="success radius around the true goal (default 0.5 m for a pose, 1 m for a picture)")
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
                           tolerance_m=args.tolerance, show_progress=not args.quiet)
    except ConfigError as exc:
        sys.stderr.write(f"cogmap reach: {exc}\n")
        return 2
    if args.json:
        sys.stdout.write(json.dumps(result, indent=1) + "\n")
    else:
        verdict = {True: "reached", False: "not reached", None: "success unknown (no true goal pose)"}[
            result["success"]]
        claim = "the planner says reached" if result["planner_says_reached"] else \
            "the planner did not find the goal" if result["not_found"] else f"ended: {result['finished']}"
        error = f", ended {result['final_error_m']:.2f} m from the goal" if result.get("final_error_m") is not None \
            else ""
        sys.stderr.write(f"{verdict} ({claim}{', a FALSE REACH' if result.get('false_reach') else ''}): "
                         f"{result.get('path_m') or 0.0:.1f} m driven"
                         + (f", shortest {result['shortest_m']:.1f} m" if result.get("shortest_m") else "")
                         + error + "\n")
    return {True: 0, False: 1, None: 3}[result["success"]]


if __name__ == "__main__":
    raise SystemExit(main())
