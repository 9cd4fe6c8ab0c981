"""The report of a fleet's exploration: each robot's own report, and the team's.

``OUT/<robot_id>/`` holds each robot's usual report (``evaluation.report.write_report``: its metrics,
trajectory, cognitive map, occupancy grid). ``OUT/metrics.json`` is the team's: per robot its
distance, its own coverage, interventions, collisions with other robots and how it ended; for the
team the coverage of the union of what every robot's lidar saw against the team's elapsed simulated
time (the robots share one clock), the simulated time to 90/95/99 % of the coverage ceiling, the
overlap (area seen by two robots or more over the area seen), collisions and interventions.
``OUT/team_coverage.csv`` and ``OUT/team_coverage.png`` are the team's coverage over simulated time;
``OUT/map.png`` the world with each robot's true path in its colour.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2

from evaluation.report import RunRecord, coverage_ceiling, write_csv, write_image, write_report
from runtime.files import write_json_atomic
from worlds.maps import World

BGR = tuple[int, int, int]


@dataclass(frozen=True)
class TeamSample:
    """The team's coverage at one tick (every robot's truth carries it)."""

    tick: int
    sim_time_s: float
    coverage_fraction: float
    covered_m2: float
    overlap_m2: float
    coverage_ceiling: float | None


def robot_colour(index: int) -> BGR:
    """A distinct, saturated colour for robot ``index`` (BGR)."""
    r, g, b = colorsys.hsv_to_rgb((index * 0.61803398875 + 0.02) % 1.0, 0.9, 0.85)
    return int(b * 255), int(g * 255), int(r * 255)


def time_to_coverage(samples: list[TeamSample], fraction: float) -> float | None:
    """Simulated time when the team's coverage first reached ``fraction`` (None if it never did)."""
    for s in samples:
        if s.coverage_fraction >= fraction:
            return round(s.sim_time_s, 2)
    return None


def team_metrics(records: dict[str, RunRecord], team: list[TeamSample], *, collisions: dict[str, int],
                 world: World, parameters: dict[str, Any]) -> dict[str, Any]:
    """The team's ``metrics.json``: per robot and for the team (see the module docstring)."""
    ceilings = [c for c in (coverage_ceiling(r.truth) for r in records.values()) if c is not None]
    ceilings += [s.coverage_ceiling for s in team if s.coverage_ceiling is not None]
    ceiling = max(ceilings) if ceilings else None
    target = ceiling or 1.0
    last = team[-1] if team else None
    robots: dict[str, Any] = {}
    for rid, record in records.items():
        t = record.truth[-1] if record.truth else None
        robots[rid] = {
            "start": [round(v, 3) for v in record.start_pose],
            "rig": record.parameters.get("rig"),
            "distance_m": round(t.distance_m, 3) if t else 0.0,
            "coverage_fraction": round(t.coverage_fraction, 4) if t else 0.0,
            "steps": record.steps, "places": record.places, "interventions": record.interventions,
            "robot_collisions": collisions.get(rid, 0), "finished": record.finished,
        }
    covered = last.covered_m2 if last else 0.0
    reached = last.coverage_fraction if last else 0.0
    return {
        "world": next(iter(records.values())).world if records else world.name,
        "robots": robots,
        "robot_count": len(records),
        "team_coverage_fraction": round(reached, 4),
        "coverage_ceiling": round(ceiling, 5) if ceiling is not None else None,
        "team_coverage_of_ceiling": round(min(1.0, reached / target), 4),
        "team_covered_m2": round(covered, 2),
        "overlap_m2": round(last.overlap_m2, 2) if last else 0.0,
        "overlap_fraction": round(last.overlap_m2 / covered, 4) if last and covered > 0 else 0.0,
        "sim_time_s": round(last.sim_time_s, 1) if last else 0.0,
        "time_to_90_s": time_to_coverage(team, 0.90 * target),
        "time_to_95_s": time_to_coverage(team, 0.95 * target),
        "time_to_99_s": time_to_coverage(team, 0.99 * target),
        "distance_m": round(sum(r["distance_m"] for r in robots.values()), 3),
        "robot_collisions": sum(collisions.values()),
        "interventions": sum(r.interventions for r in records.values()),
        "ended_by_itself": bool(records) and all(r.finished == "complete" for r in records.values()),
        "wall_s": round(max((r.wall_s for r in records.values()), default=0.0), 2),
        **parameters,
    }


def draw_team_map(records: dict[str, RunRecord], world: World, metrics: dict[str, Any]) -> Any:
    """The world with each robot's true path in its colour (a ring at its start, a dot at its end)."""
    from evaluation.drawings import Canvas  # OpenCV rasters of the report

    canvas = Canvas(world)
    legend = []
    for index, (rid, record) in enumerate(records.items()):
        colour = robot_colour(index)
        path = [(t.x_m, t.y_m) for t in record.truth]
        canvas.polyline(path, colour, 2)
        radius = max(4, canvas.scale * 2)
        cv2.circle(canvas.image, canvas.px(*record.start_pose[:2]), radius, colour, 2, cv2.LINE_AA)
        if path:
            cv2.circle(canvas.image, canvas.px(*path[-1]), radius, colour, -1, cv2.LINE_AA)
        legend.append((rid, colour, metrics["robots"][rid]["distance_m"]))
    canvas.text(f"{metrics['world']}: {len(records)} robots, team coverage "
                f"{metrics['team_coverage_fraction'] * 100:.1f}% in {metrics['sim_time_s']:.0f} s simulated, "
                f"overlap {metrics['overlap_fraction'] * 100:.0f}%, "
                f"{metrics['robot_collisions']} collisions", 0)
    x = 8
    for rid, colour, distance in legend:
        label = f"{rid} {distance:.0f} m"
        cv2.putText(canvas.image, label, (x, 38), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
        x += 12 + cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)[0][0]
    return canvas.image


def write_team_report(out: Path, records: dict[str, RunRecord], team: list[TeamSample], world: World, *,
                      collisions: dict[str, int], parameters: dict[str, Any]) -> dict[str, Any]:
    """Write every robot's report into ``out/<robot_id>/`` and the team's into ``out``; the team's metrics."""
    out.mkdir(parents=True, exist_ok=True)
    for rid, record in records.items():
        write_report(out / rid, record, world)
    metrics = team_metrics(records, team, collisions=collisions, world=world, parameters=parameters)
    write_json_atomic(out / "metrics.json", metrics)
    write_csv(out / "team_coverage.csv", ["tick", "sim_time_s", "coverage_fraction", "covered_m2", "overlap_m2",
                                          "coverage_ceiling"],
              ([s.tick, f"{s.sim_time_s:.2f}", f"{s.coverage_fraction:.5f}", f"{s.covered_m2:.3f}",
                f"{s.overlap_m2:.3f}", "" if s.coverage_ceiling is None else f"{s.coverage_ceiling:.5f}"]
               for s in team))
    write_image(out / "map.png", draw_team_map(records, world, metrics))
    from evaluation.charts import Curve, coverage_figure, write_figure  # matplotlib only when a report is drawn

    ceiling = metrics["coverage_ceiling"] or 1.0
    curves = [Curve([s.sim_time_s for s in team], [s.coverage_fraction / ceiling for s in team], "team",
                    colour="black")]
    for index, (rid, record) in enumerate(records.items()):
        b, g, r = robot_colour(index)
        curves.append(Curve([t.sim_time_s for t in record.truth], [t.coverage_fraction / ceiling for t in record.truth],
                            rid, colour=f"#{r:02x}{g:02x}{b:02x}", style="--"))
    write_figure(out / "team_coverage.png", coverage_figure(
        curves, title=f"{metrics['world']}: team coverage against simulated time", mark_guides=True,
        xlabel="simulated time (s)", unit="s", ylabel=f"coverage of the ceiling ({ceiling * 100:.2f} % of the "
        "reachable area)"))
    return metrics
