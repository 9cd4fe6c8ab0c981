"""Goal runs after an exploration: send goals one after another and judge each from the truth.

Shared by ``cogmap reach`` (one goal), ``cogmap bench reach`` (many goals per world) and the
goal-reaching part of ``cogmap bench explore`` (the paper's Fig. 7). ``run_goals`` resumes the
whole system from copies of an exploration's checkpoints (the exploration folder is not changed)
and pursues each ``GoalSpec`` in turn from where the previous one ended (``Harness.pursue``: each
starts at rest with its own limits); ``judge`` turns one goal's part of the record into its result.

How a goal is judged (``judge``): ``planner_says_reached`` is the planner's own claim (its last
decision of the goal was ``goal_reached``), ``not_found`` that it reported the goal not found
after exploring everything; ``success`` is the truth: the final true position within the goal's
tolerance of where the goal really is (a pose goal's pose, a picture's rendering pose read from
its PNG, ``evaluation.pictures``), and None when that is unknown. A claim that the truth
contradicts is a **false reach** when the robot ended far from the goal (more than
``FALSE_REACH_FACTOR`` times the tolerance: 1 m from a pose, 2 m from a picture's pose) and a
**near miss** when it ended beyond the tolerance but not that far; both are failures.
``path_ratio`` is the distance driven over the shortest collision-free path on the true map
(``evaluation.paths``).
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from evaluation.explore import composition
from evaluation.harness import Harness, Limits, MissionSpan
from evaluation.paths import grid_distances, inflate
from evaluation.report import RunRecord, load_record
from runtime.compose import Compose
from schemas.base import Image, Point2D
from schemas.errors import ConfigError
from schemas.mission import MissionKind
from schemas.robot import RobotBody
from worlds.maps import World

GoalKind = Literal["pose", "front", "panorama", "view"]

POSE_TOLERANCE_M = 0.5
"""A pose goal is reached within this of the pose."""
IMAGE_TOLERANCE_M = 1.0
"""A picture goal is reached within this of where the picture was taken: a picture tells the place, not
the centimetre (places are 0.5 m apart, and a panorama is recognised over about a metre)."""
FALSE_REACH_FACTOR = 2.0
"""A claim that ends farther than this many tolerances from the goal is a false reach (nearer: a near miss)."""
PATH_POINTS = 400
"""Most true-path points kept per goal result (for the pictures)."""


@dataclass(frozen=True)
class GoalSpec:
    """One goal to pursue.

    Attributes:
        kind: ``pose``, ``front`` (one camera image), ``panorama`` or ``view`` (a view id).
        true_xy: Where the goal really is (world frame), None if unknown (``success`` is then None).
        pose_xy: The goal pose (world frame) of a pose goal.
        image: The picture of an image goal.
        view_id: The view of a view goal.
        tolerance_m: Success radius around ``true_xy`` (default by kind).
        label: Free text carried into the result (e.g. ``near``/``anywhere``).
        source: Where the goal came from (e.g. a picture's path), carried into the result.
        max_steps: Decisions allowed for this goal.
        max_distance_m: Distance allowed for this goal.
        max_wall_s: Wall time allowed for this goal.
    """

    kind: GoalKind
    true_xy: tuple[float, float] | None = None
    pose_xy: tuple[float, float] | None = None
    image: Image | None = None
    view_id: int = -1
    tolerance_m: float | None = None
    label: str = ""
    source: str = ""
    max_steps: int = 400
    max_distance_m: float = 200.0
    max_wall_s: float = 300.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def tolerance(self) -> float:
        """The success radius, metres."""
        if self.tolerance_m is not None:
            return self.tolerance_m
        return POSE_TOLERANCE_M if self.kind == "pose" else IMAGE_TOLERANCE_M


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
    return array_image(pixels)


def array_image(pixels: np.ndarray) -> Image:
    """A BGR (H, W, 3) or grey (H, W) uint8 array as an image message."""
    a = np.ascontiguousarray(pixels, dtype=np.uint8)
    h, w = a.shape[:2]
    return Image(width_px=w, height_px=h, encoding="bgr8" if a.ndim == 3 else "mono8", data=a.tobytes())


def mission_fields(spec: GoalSpec, start_pose: tuple[float, float, float]) -> dict[str, Any]:
    """The ``Mission`` fields of a goal (reach, no exploration weight: the paper's goal setting)."""
    fields: dict[str, Any] = {"exploration_weight": 0.0}
    if spec.kind == "pose":
        if spec.pose_xy is None:
            raise ConfigError("a pose goal needs its pose")
        bx, by = world_to_believed(start_pose, *spec.pose_xy)
        fields["goal_believed"] = Point2D(x_m=bx, y_m=by)
    elif spec.kind == "view":
        fields["goal_view_id"] = spec.view_id
    else:
        if spec.image is None:
            raise ConfigError(f"a {spec.kind} goal needs its picture")
        fields["goal_image"] = spec.image
    return fields


class ShortestPaths:
    """Shortest collision-free path lengths on a world's true map, the inflated grid computed once."""

    def __init__(self, world: World, *, robot_radius_m: float = RobotBody().radius_m):
        self.world = world
        self.free = inflate(world.free, radius_cells=robot_radius_m / world.resolution_m)

    def length_m(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> float:
        """Path length between two world points, metres (inf if none)."""
        world = self.world
        dist = grid_distances(self.free, world.cell_of(*start_xy), resolution_m=world.resolution_m)
        r, c = world.cell_of(*goal_xy)
        if not (0 <= r < dist.shape[0] and 0 <= c < dist.shape[1]):
            return math.inf
        if not self.free[r, c]:
            window = dist[max(0, r - 4):r + 5, max(0, c - 4):c + 5]
            return float(window.min()) if window.size else math.inf
        return float(dist[r, c])


def _thin(points: list[tuple[float, float]], most: int) -> list[list[float]]:
    stride = max(1, math.ceil(len(points) / most))
    kept = points[::stride]
    if points and kept[-1] != points[-1]:
        kept.append(points[-1])
    return [[round(x, 3), round(y, 3)] for x, y in kept]


def judge(spec: GoalSpec, span: MissionSpan, record: RunRecord, paths: ShortestPaths | None) -> dict[str, Any]:
    """The result of one goal from its part of the record (see the module docstring).

    Args:
        spec: The goal.
        span: Where its samples are in ``record`` (``Harness.pursue``).
        record: The run's record.
        paths: Shortest paths on the true map (None: no ``shortest_m`` / ``path_ratio``).

    Returns:
        JSON-able: ``success`` (None when the truth is unknown), ``planner_says_reached``,
        ``false_reach``, ``near_miss``, ``not_found``, ``outcome`` (``reached``, ``false_reach``,
        ``near_miss``, ``not_found``, ``stopped``: the planner ended it otherwise, or the limit that
        ended it, or ``unknown``),
        ``final_error_m``, ``path_m``, ``shortest_m``, ``path_ratio``, poses and counts.
    """
    truth = record.truth[span.truth_from:span.truth_to]
    decisions = record.decisions[span.decisions_from:span.decisions_to]
    last_stage = decisions[-1].stage if decisions else ""
    complete = span.finished == "complete"
    says_reached = complete and last_stage == "goal_reached"
    not_found = complete and last_stage == "explore_complete"
    result: dict[str, Any] = {
        "kind": spec.kind, "label": spec.label, "source": spec.source, "finished": span.finished,
        "planner_says_reached": says_reached, "not_found": not_found,
        "last_reason": decisions[-1].reason if decisions else "", "steps": len(decisions),
        "interventions": span.interventions, "wall_s": round(span.wall_s, 2), "tolerance_m": spec.tolerance,
        "goal": {"pose": list(spec.pose_xy) if spec.pose_xy else None, "view": spec.view_id if spec.kind == "view"
                 else None, "image": spec.source if spec.kind in ("front", "panorama") else None},
        **spec.extra,
    }
    if not truth:
        result.update({"success": None, "false_reach": None, "near_miss": None, "outcome": "unknown",
                       "path_m": None})
        return result
    first, last = truth[0], truth[-1]
    start_xy, final_xy = (first.x_m, first.y_m), (last.x_m, last.y_m)
    path_m = last.distance_m - first.distance_m
    result.update({"path_m": round(path_m, 3), "start_true": [round(v, 3) for v in start_xy],
                   "final_true": [round(v, 3) for v in final_xy],
                   "path_true": _thin([(t.x_m, t.y_m) for t in truth], PATH_POINTS)})
    if spec.true_xy is None:
        result.update({"success": None, "false_reach": None, "near_miss": None, "goal_true": None,
                       "final_error_m": None,
                       "shortest_m": None, "path_ratio": None,
                       "outcome": "not_found" if not_found else "unknown"})
        return result
    error = math.dist(final_xy, spec.true_xy)
    success = error <= spec.tolerance
    false_reach = says_reached and error > FALSE_REACH_FACTOR * spec.tolerance
    near_miss = says_reached and not success and not false_reach
    shortest = paths.length_m(start_xy, spec.true_xy) if paths is not None else math.inf
    if success:
        outcome = "reached"
    elif false_reach:
        outcome = "false_reach"
    elif near_miss:
        outcome = "near_miss"
    elif not_found:
        outcome = "not_found"
    else:
        outcome = "stopped" if complete else (span.finished or "stopped")
    result.update({
        "goal_true": [round(v, 3) for v in spec.true_xy], "final_error_m": round(error, 3), "success": success,
        "false_reach": false_reach, "near_miss": near_miss, "outcome": outcome,
        "shortest_m": round(shortest, 3) if math.isfinite(shortest) else None,
        "path_ratio": round(path_m / shortest, 3) if math.isfinite(shortest) and shortest > 0.3 else None,
    })
    return result


def resume_from(source: Path, out: Path) -> RunRecord:
    """Check ``source`` is a finished exploration and copy its checkpoints into ``out/state``.

    Returns:
        The exploration's record (its start pose defines the believed frame).

    Raises:
        ConfigError: ``source`` is not an exploration folder, or ``out`` is ``source``.
    """
    explored = load_record(source / "state" / "harness.json")
    if explored is None or not (source / "metrics.json").exists():
        raise ConfigError(f"--from {source}: not the folder of a finished 'cogmap explore' run")
    if out.resolve() == source.resolve():
        raise ConfigError("--out must differ from --from: the exploration is kept as it was")
    if (out / "state").exists():
        shutil.rmtree(out / "state")
    out.mkdir(parents=True, exist_ok=True)
    shutil.copytree(source / "state", out / "state", ignore=shutil.ignore_patterns("harness.json*"))
    return explored


def run_goals(compose: Compose, out: Path, goals: Sequence[GoalSpec], *, explored: RunRecord, world: World,
              progress: Callable[[dict[str, Any]], None] | None = None,
              on_result: Callable[[dict[str, Any]], None] | None = None) -> tuple[list[dict[str, Any]], RunRecord]:
    """Pursue ``goals`` one after another in one run of ``compose`` (checkpoints already in ``out/state``).

    Args:
        compose: The composition (``evaluation.explore.build_compose`` with ``out``'s state folders).
        out: The run folder (logs in ``out/logs``).
        goals: The goals, in order; each starts where the previous one ended.
        explored: The exploration's record (start pose: the believed frame).
        world: The true map.
        progress: Called with the harness status (a progress bar).
        on_result: Called with each goal's result as soon as it is judged.

    Returns:
        The results (``judge``), in order, and the run's record.
    """
    record = RunRecord(world=world.name, start_pose=explored.start_pose, last_mission_id=explored.last_mission_id)
    paths = ShortestPaths(world)
    results = []
    with composition(compose, out) as (supervisor, bus):
        harness = Harness(bus, record, limits=Limits(), progress=progress, check_failed=supervisor.failure)
        harness.resumed = True  # keep the exploration's start pose: it defines the believed frame
        harness.wait_for_truth()
        try:
            for spec in goals:
                span = harness.pursue(MissionKind.REACH, mission_fields(spec, explored.start_pose),
                                      max_steps=spec.max_steps, max_distance_m=spec.max_distance_m,
                                      max_wall_s=spec.max_wall_s)
                result = judge(spec, span, record, paths)
                results.append(result)
                if on_result is not None:
                    on_result(result)
            harness.send_mission(MissionKind.STOP)
        finally:
            harness.close()
    return results, record


def rates(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success, false-reach and not-found rates, path ratios and final errors of a set of goal results.

    ``success_rate`` and ``false_reach_rate`` count over the goals whose truth is known;
    ``path_ratio`` (median, p90) over the successful ones, as the paper compares paths of reached goals.
    """
    judged = [r for r in results if r.get("success") is not None]
    n = len(judged)

    def share(key: str) -> float | None:
        return round(sum(bool(r.get(key)) for r in judged) / n, 3) if n else None

    ratios = sorted(r["path_ratio"] for r in judged if r.get("success") and r.get("path_ratio") is not None)
    errors = sorted(r["final_error_m"] for r in judged if r.get("final_error_m") is not None)

    def q(values: list[float], p: float) -> float | None:
        return round(float(np.quantile(values, p)), 3) if values else None

    return {"goals": len(results), "judged": n, "success_rate": share("success"),
            "false_reach_rate": share("false_reach"), "near_miss_rate": share("near_miss"),
            "not_found_rate": share("not_found"),
            "path_ratio_median": q(ratios, 0.5), "path_ratio_p90": q(ratios, 0.9),
            "final_error_m_median": q(errors, 0.5), "interventions": sum(r.get("interventions", 0) for r in results)}
