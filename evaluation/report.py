"""Run reports: metrics, the trajectory file and the pictures of an exploration.

Pure functions of a ``RunRecord`` (what the harness heard on the bus) and the world map; the only
I/O is ``write_report``. The pictures are drawn by ``evaluation.drawings``.

Frames: the believed frame equals the odometry frame at the first observation, and odometry starts
at ``(0, 0, 0)`` where the robot starts, so ``world = start_pose ∘ believed``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from evaluation.export import write_cognitive_map, write_ros_map
from runtime.files import DamagedFile, read_verified, write_atomic, write_json_atomic, write_text_atomic, write_verified
from schemas.belief import BeliefState, MapSnapshot, OccupancyGrid
from schemas.planner import Decision
from schemas.simulator import TruthState
from worlds.maps import World

if TYPE_CHECKING:
    pass

BGR = tuple[int, int, int]
HOME_RADIUS_M = 0.5


@dataclass
class TruthSample:
    """One ground-truth sample."""

    tick: int
    sim_time_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    distance_m: float
    coverage_fraction: float
    covered_m2: float
    coverage_ceiling: float | None = None


@dataclass
class BeliefSample:
    """The belief's pose at one step, with the truth at that moment."""

    step: int
    tick: int
    sim_time_s: float
    true_x_m: float
    true_y_m: float
    true_yaw_rad: float
    believed_x_m: float
    believed_y_m: float
    believed_yaw_rad: float
    place_id: int
    localised: bool
    confidence: float


@dataclass
class DecisionSample:
    """One planner decision with the truth when it arrived."""

    step: int
    sim_time_s: float
    distance_m: float
    coverage_fraction: float
    mode: str
    action: int
    target_place_id: int
    latency_ms: float
    reason: str
    stage: str = ""
    goal_place_id: int = -1
    path_steps: float | None = None
    info_gain_nats: float | None = None
    value_nats: float | None = None


@dataclass
class RunRecord:
    """Everything a run report is made of.

    ``snapshot`` (the final cognitive map) and ``grid`` (the belief's final occupancy grid, believed
    frame) are asked of the belief at the end of the run and are not saved with the record. The
    ``home_*`` fields describe the way home of ``--return-home``: where it began (distance travelled,
    decisions so far) and how it ended. ``last_mission_id`` is the id of the last mission sent (a
    resumed run or a reach from this run goes on counting), ``failure`` the one line of a service
    that stopped on a fatal error (the run then ended ``failed``). ``observation_points`` are the
    true positions where perception took a panorama, ``observation_views`` the view id it gave each
    (same order; shorter in records written before it existed).
    """

    world: str
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    truth: list[TruthSample] = field(default_factory=list)
    beliefs: list[BeliefSample] = field(default_factory=list)
    observation_points: list[tuple[float, float]] = field(default_factory=list)
    observation_views: list[int] = field(default_factory=list)
    decision_ms: list[float] = field(default_factory=list)
    decisions: list[DecisionSample] = field(default_factory=list)
    steps: int = 0
    places: int = 0
    views: int = 0
    interventions: int = 0
    kicks: int = 0
    recovery_missions: int = 0
    service_handle_ms: dict[str, dict[str, float]] = field(default_factory=dict)
    rejected_messages: int = 0
    wall_s: float = 0.0
    finished: str = ""
    snapshot: MapSnapshot | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    return_home: bool = False
    home_from_distance_m: float | None = None
    home_from_steps: int | None = None
    home_finished: str = ""
    grid: OccupancyGrid | None = None
    reachable_area_m2: float = 0.0
    last_mission_id: int = 0
    failure: str = ""


def decision_sample(msg: Decision, truth: TruthState | None) -> DecisionSample:
    """The record's sample of one ``Decision``, with the truth heard last (zeros before any)."""
    t, d = truth, msg.diagnostics
    return DecisionSample(
        msg.step, t.sim_time_s if t else 0.0, t.distance_m if t else 0.0, t.coverage_fraction if t else 0.0,
        msg.mode.value, msg.action, msg.target_place_id, msg.latency_ms, msg.reason,
        stage=d.stage.value if d else "", goal_place_id=d.goal_place_id if d else -1,
        path_steps=d.path_steps if d else None, info_gain_nats=d.info_gain_nats if d else None,
        value_nats=d.value_nats if d else None)


def truth_at(truths: list[TruthSample], sim_time_s: float) -> TruthSample | None:
    """The truth when a message stamped ``sim_time_s`` was made (the sensors' time), else the latest.

    A belief state answers an observation whose scan is of an earlier tick than the truth heard
    last; judging it against the later truth would blame it for a teleport it could not have seen.
    Searches the last 200 samples (a few seconds of simulated time).
    """
    for t in reversed(truths[-200:]):
        if t.sim_time_s <= sim_time_s + 1e-6:
            return t
    return truths[-1] if truths else None


def belief_sample(msg: BeliefState, truths: list[TruthSample]) -> BeliefSample | None:
    """The record's sample of one ``BeliefState``, paired with the truth at its observation's time."""
    t = truth_at(truths, msg.stamp_ns / 1e9)
    if t is None:
        return None
    return BeliefSample(msg.step, t.tick, t.sim_time_s, t.x_m, t.y_m, t.yaw_rad, msg.believed.x_m,
                        msg.believed.y_m, msg.believed.yaw_rad, msg.current_place_id, msg.localised, msg.confidence)


def save_record(path: Path, record: RunRecord) -> None:
    """Write ``record`` as JSON (atomically, verified, one generation kept), so ``--resume`` can go on with it.

    Raises:
        OSError: The folder cannot be written (a full or read-only disk).
    """
    data = dataclasses.asdict(dataclasses.replace(record, snapshot=None, grid=None))
    write_verified(path, json.dumps(data).encode())


def load_record(path: Path) -> RunRecord | None:
    """A record saved by ``save_record``, or None if there is none or no intact generation of it.

    A damaged file is set aside and the previous generation used (``runtime.files.read_verified``).
    """
    try:
        payload = read_verified(path)
        if payload is None:
            return None
        data = json.loads(payload)
    except (DamagedFile, OSError, ValueError):
        return None
    data["truth"] = [TruthSample(**t) for t in data.get("truth", [])]
    data["beliefs"] = [BeliefSample(**b) for b in data.get("beliefs", [])]
    data["decisions"] = [DecisionSample(**d) for d in data.get("decisions", [])]
    data["observation_points"] = [tuple(p) for p in data.get("observation_points", [])]
    data["start_pose"] = tuple(data.get("start_pose", (0.0, 0.0, 0.0)))
    try:
        return RunRecord(**data)
    except TypeError:
        return None


def believed_to_world(start: tuple[float, float, float], x_m: float, y_m: float) -> tuple[float, float]:
    """A believed-frame point in the world frame, given the robot's true start pose."""
    sx, sy, syaw = start
    c, s = math.cos(syaw), math.sin(syaw)
    return sx + c * x_m - s * y_m, sy + s * x_m + c * y_m


def truth_sample(t: TruthState) -> TruthSample:
    """The run record's sample of one ``TruthState``."""
    return TruthSample(t.tick, t.sim_time_s, t.true_x_m, t.true_y_m, t.true_yaw_rad, t.distance_m,
                       t.coverage_fraction, t.covered_m2, t.coverage_ceiling)


def distance_to_coverage(truth: list[TruthSample], fraction: float) -> float | None:
    """Distance travelled when coverage first reached ``fraction`` (None if it never did)."""
    for sample in truth:
        if sample.coverage_fraction >= fraction:
            return round(sample.distance_m, 3)
    return None


def coverage_ceiling(truth: list[TruthSample]) -> float | None:
    """The run's coverage ceiling: the largest the simulator reported (None if it never did).

    The simulator reports it once computed, and it can only grow (by what the robot saw that the
    ceiling's lattice missed), so the largest is the final one.
    """
    values = [t.coverage_ceiling for t in truth if t.coverage_ceiling is not None]
    return max(values) if values else None


def coverage_metrics(truth: list[TruthSample]) -> dict[str, Any]:
    """Coverage reached, the ceiling, their ratio and the distances to 90/95/99 % of the ceiling.

    Without a ceiling (a simulator that did not compute one) the thresholds are of the reachable
    area itself, and ``coverage_ceiling`` is None.
    """
    last = truth[-1] if truth else None
    ceiling = coverage_ceiling(truth)
    target = ceiling if ceiling else 1.0
    reached = last.coverage_fraction if last else 0.0
    return {
        "coverage_fraction": round(reached, 4),
        "coverage_ceiling": round(ceiling, 5) if ceiling is not None else None,
        "coverage_of_ceiling": round(min(1.0, reached / target), 4),
        "distance_to_90_m": distance_to_coverage(truth, 0.90 * target),
        "distance_to_95_m": distance_to_coverage(truth, 0.95 * target),
        "distance_to_99_m": distance_to_coverage(truth, 0.99 * target),
    }


def view_coverage_fraction(free: np.ndarray, points: list[tuple[int, int]], *, radius_cells: float) -> float:
    """Share of free cells within ``radius_cells`` of a cell where a panorama was taken.

    Args:
        free: Free cells, shape (rows, cols), bool.
        points: ``(row, col)`` cells of the panoramas.
        radius_cells: Radius in cells.
    """
    if not points or not free.any():
        return 0.0
    seeds = np.full(free.shape, 255, np.uint8)
    for r, c in points:
        if 0 <= r < free.shape[0] and 0 <= c < free.shape[1]:
            seeds[r, c] = 0
    dist = cv2.distanceTransform(seeds, cv2.DIST_L2, 5)
    return float(np.count_nonzero((dist <= radius_cells) & free) / np.count_nonzero(free))


def percentile(values: list[float], q: float) -> float | None:
    """The ``q`` quantile (0-1) of ``values`` (None if empty)."""
    if not values:
        return None
    return round(float(np.quantile(np.asarray(values), q)), 3)


def home_metrics(record: RunRecord) -> dict[str, Any]:
    """The way home of ``--return-home``, judged from the simulator's truth (all None if not asked for).

    ``returned_home``: the way home was driven and the final true position lies within
    ``HOME_RADIUS_M`` of the true start. ``exploration_distance_m`` and ``home_distance_m`` split
    the distance travelled where the way home began.
    """
    last = record.truth[-1] if record.truth else None
    if not record.return_home:
        return {"returned_home": None, "exploration_distance_m": None, "home_distance_m": None, "home_steps": None,
                "home_finished": None, "home_error_m": None}
    total = last.distance_m if last else 0.0
    began = record.home_from_distance_m
    error = math.dist((last.x_m, last.y_m), record.start_pose[:2]) if last else None
    return {
        "returned_home": began is not None and error is not None and error <= HOME_RADIUS_M,
        "exploration_distance_m": round(began if began is not None else total, 3),
        "home_distance_m": round(total - began, 3) if began is not None else None,
        "home_steps": record.steps - record.home_from_steps if record.home_from_steps is not None else None,
        "home_finished": record.home_finished or None,
        "home_error_m": round(error, 3) if error is not None else None,
    }


def compute_metrics(record: RunRecord, world: World) -> dict[str, Any]:
    """The ``metrics.json`` of a run (see the README of ``cogmap explore``)."""
    last = record.truth[-1] if record.truth else None
    cells = [world.cell_of(x, y) for x, y in record.observation_points]
    return {
        "world": record.world,
        **coverage_metrics(record.truth),
        "covered_m2": round(last.covered_m2, 2) if last else 0.0,
        "reachable_area_m2": round(record.reachable_area_m2, 2),
        "free_area_m2": round(world.free_area_m2, 2),
        "distance_m": round(last.distance_m, 3) if last else 0.0,
        "ended_by_itself": record.finished == "complete",
        "view_coverage_fraction": round(view_coverage_fraction(world.free, cells,
                                                               radius_cells=2.0 / world.resolution_m), 4),
        "sim_time_s": round(last.sim_time_s, 1) if last else 0.0,
        "steps": record.steps,
        "places": record.places,
        "views": record.views,
        "interventions": record.interventions,
        "stall_kicks": record.kicks,
        "recovery_missions": record.recovery_missions,
        "wall_s": round(record.wall_s, 2),
        "decision_ms_p50": percentile(record.decision_ms, 0.5),
        "decision_ms_p99": percentile(record.decision_ms, 0.99),
        "rejected_messages": record.rejected_messages,
        "service_handle_ms": record.service_handle_ms,
        "finished": record.finished,
        **home_metrics(record),
        **truth_metrics(record),
        **record.parameters,
    }


def truth_metrics(record: RunRecord) -> dict[str, Any]:
    """Where the map's places are, and how the belief took teleports (``evaluation.kidnap``)."""
    from evaluation.kidnap import kidnap_section, place_errors  # it reads records: imported here, not at the top

    return {**place_errors(record), **kidnap_section(record)}


def write_image(path: Path, image: np.ndarray) -> None:
    """Write a PNG atomically."""
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"could not encode {path} as PNG")
    write_atomic(path, png.tobytes())


def write_csv(path: Path, header: list[str], rows: Iterable[list[Any]]) -> None:
    """Write a CSV file atomically (``runtime.files``)."""
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    writer.writerows(rows)
    write_text_atomic(path, text.getvalue())


def write_decisions(path: Path, record: RunRecord) -> None:
    """Every decision of ``record`` with the truth when it arrived and the planner's reason, as CSV."""
    def num(value: float | None) -> str:
        return "" if value is None else f"{value:.3f}"

    write_csv(path, ["step", "sim_time_s", "distance_m", "coverage_fraction", "mode", "stage", "action",
                     "target_place_id", "goal_place_id", "path_steps", "info_gain_nats", "value_nats", "latency_ms",
                     "reason"],
              ([d.step, f"{d.sim_time_s:.2f}", f"{d.distance_m:.3f}", f"{d.coverage_fraction:.5f}", d.mode, d.stage,
                d.action, d.target_place_id, d.goal_place_id, num(d.path_steps), num(d.info_gain_nats),
                num(d.value_nats), f"{d.latency_ms:.2f}", d.reason] for d in record.decisions))


def _trajectory_rows(record: RunRecord) -> Iterator[list[Any]]:
    for b in record.beliefs:
        wx, wy = believed_to_world(record.start_pose, b.believed_x_m, b.believed_y_m)
        yield [b.step, b.tick, f"{b.sim_time_s:.2f}", f"{b.true_x_m:.4f}", f"{b.true_y_m:.4f}", f"{b.true_yaw_rad:.4f}",
               f"{b.believed_x_m:.4f}", f"{b.believed_y_m:.4f}", f"{b.believed_yaw_rad:.4f}", f"{wx:.4f}", f"{wy:.4f}",
               b.place_id, int(b.localised), f"{b.confidence:.3f}",
               f"{math.hypot(wx - b.true_x_m, wy - b.true_y_m):.4f}"]


def write_report(out_dir: Path, record: RunRecord, world: World) -> dict[str, Any]:
    """Write ``metrics.json``, ``trajectory.csv``, ``coverage.csv``, ``decisions.csv``, the pictures and the exports.

    The exports (``evaluation.export``) are the belief's final occupancy grid as a ROS map in the world
    frame (``map.pgm``, ``map.yaml``) and the cognitive map (``cogmap.json``), when the belief answered.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(record, world)
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_csv(out_dir / "trajectory.csv",
              ["step", "tick", "sim_time_s", "true_x_m", "true_y_m", "true_yaw_rad", "believed_x_m", "believed_y_m",
               "believed_yaw_rad", "believed_world_x_m", "believed_world_y_m", "place_id", "localised", "confidence",
               "error_m"],
              _trajectory_rows(record))
    write_csv(out_dir / "coverage.csv", ["tick", "sim_time_s", "distance_m", "coverage_fraction", "covered_m2",
                                         "coverage_ceiling"],
              ([t.tick, f"{t.sim_time_s:.2f}", f"{t.distance_m:.3f}", f"{t.coverage_fraction:.5f}",
                f"{t.covered_m2:.3f}", "" if t.coverage_ceiling is None else f"{t.coverage_ceiling:.5f}"]
               for t in record.truth))
    write_decisions(out_dir / "decisions.csv", record)
    from evaluation.charts import write_figure  # matplotlib only when a report is drawn
    from evaluation.drawings import draw_coverage, draw_drift, draw_map  # they use this module's metrics

    write_image(out_dir / "map.png", draw_map(record, world))

    write_figure(out_dir / "coverage.png", draw_coverage(record))
    write_image(out_dir / "drift.png", draw_drift(record, world))
    if record.grid is not None and record.grid.width_cells and record.grid.height_cells:
        write_ros_map(out_dir, record.grid, record.start_pose, world=record.world)
    if record.snapshot is not None:
        write_cognitive_map(out_dir / "cogmap.json", record.snapshot, record.start_pose, world=record.world)
    return metrics
