"""The pictures of a run report, drawn from a ``RunRecord`` and the world map.

The map rasters are drawn with OpenCV: the cognitive map over the world (the paper's Fig. 2) and
the true against the believed trajectory (Fig. 8); the chart of coverage against distance
travelled (Fig. 6) is a matplotlib figure (``evaluation.charts``).
"""

from __future__ import annotations

import colorsys
import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

from evaluation.report import BGR, RunRecord, believed_to_world, coverage_ceiling
from worlds.maps import World
from worlds.scenario import load_scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def view_colour(view_id: int) -> BGR:
    """A distinct colour per view id (grey for none)."""
    if view_id < 0:
        return (150, 150, 150)
    h = (view_id * 0.61803398875) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.85, 0.9)
    return int(b * 255), int(g * 255), int(r * 255)


class Canvas:
    """The world map at a scale that makes the long side about 1,000 px, under a caption band."""

    HEADER_PX = 46

    def __init__(self, world: World, *, target_px: int = 1000):
        self.world = world
        free = world.free
        self.scale = max(2, int(math.ceil(target_px / max(free.shape))))
        base = np.where(free, 255, 70).astype(np.uint8)
        img = cv2.resize(base, (free.shape[1] * self.scale, free.shape[0] * self.scale),
                         interpolation=cv2.INTER_NEAREST)
        band = np.full((self.HEADER_PX, img.shape[1]), 255, np.uint8)
        self.image = cv2.cvtColor(np.vstack([band, img]), cv2.COLOR_GRAY2BGR)

    def px(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Pixel of a world point."""
        w = self.world
        col = (x_m - w.origin_x_m) / w.resolution_m * self.scale
        row = (w.shape[0] - (y_m - w.origin_y_m) / w.resolution_m) * self.scale + self.HEADER_PX
        return int(round(col)), int(round(row))

    def polyline(self, points: list[tuple[float, float]], colour: BGR, thickness: int = 1) -> None:
        """Draw a world-frame polyline."""
        if len(points) >= 2:
            pts = np.array([self.px(x, y) for x, y in points], np.int32).reshape(-1, 1, 2)
            cv2.polylines(self.image, [pts], False, colour, thickness, cv2.LINE_AA)

    def text(self, text: str, line: int, colour: BGR = (0, 0, 0)) -> None:
        """Caption line ``line`` (0 or 1) in the band above the map."""
        cv2.putText(self.image, text, (8, 18 + 20 * line), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)


def draw_obstacles(canvas: Canvas, scenario_path: str | None, end_s: float) -> None:
    """Scenario obstacles: where they started (dashed outline) and where they are at the end (filled)."""
    if not scenario_path:
        return
    scenario = load_scenario(scenario_path)
    by_id = {o.id: o for o in scenario.obstacles}
    for when, filled in ((0.0, False), (end_s, True)):
        for obstacle_id, pose in scenario.obstacles_at(when).items():
            spec = by_id[obstacle_id]
            pts = np.array([canvas.px(x, y) for x, y in spec.polygon_at(pose)], np.int32).reshape(-1, 1, 2)
            colour = (40, 110, 200) if spec.lidar_visible else (200, 60, 160)
            if filled:
                cv2.fillPoly(canvas.image, [pts], colour, cv2.LINE_AA)
            else:
                cv2.polylines(canvas.image, [pts], True, colour, 1, cv2.LINE_AA)


def draw_map(record: RunRecord, world: World) -> np.ndarray:
    """The cognitive map over the world: places coloured by view id, edges thicker when more probable."""
    canvas = Canvas(world)
    draw_obstacles(canvas, record.parameters.get("scenario"), record.truth[-1].sim_time_s if record.truth else 0.0)
    canvas.polyline([(t.x_m, t.y_m) for t in record.truth], (230, 190, 120), 1)
    snap = record.snapshot
    if snap is not None:
        where = {p.place_id: believed_to_world(record.start_pose, p.x_m, p.y_m) for p in snap.places}
        best: dict[tuple[int, int], float] = {}
        for e in snap.edges:
            if e.to_place_id >= 0 and e.to_place_id != e.from_place_id:
                pair = (min(e.from_place_id, e.to_place_id), max(e.from_place_id, e.to_place_id))
                best[pair] = max(best.get(pair, 0.0), e.probability)
        widest = max(1, canvas.scale // 2)
        for (a, b), p in sorted(best.items(), key=lambda item: item[1]):
            if a in where and b in where and p > 0.05:
                shade = int(200 - 140 * p)
                cv2.line(canvas.image, canvas.px(*where[a]), canvas.px(*where[b]), (shade, shade, shade),
                         max(1, int(round(widest * p))), cv2.LINE_AA)
        radius = max(3, canvas.scale + 1)
        for place in snap.places:
            centre = canvas.px(*where[place.place_id])
            if place.visited:
                cv2.circle(canvas.image, centre, radius, view_colour(place.view_id), -1, cv2.LINE_AA)
                cv2.circle(canvas.image, centre, radius, (0, 0, 0), 1, cv2.LINE_AA)
            else:
                cv2.circle(canvas.image, centre, max(2, radius - 2), (110, 110, 110), 1, cv2.LINE_AA)
    visited = sum(p.visited for p in snap.places) if snap else 0
    canvas.text(f"{record.world}: {len(snap.places) if snap else 0} places ({visited} visited), {record.views} "
                f"views, {record.truth[-1].coverage_fraction * 100 if record.truth else 0:.1f}% lidar coverage", 0)
    canvas.text("filled: visited (colour = view id); hollow: hypothetical; lines: transitions (darker = more "
                "probable); blue: true path", 1)
    return canvas.image


def draw_drift(record: RunRecord, world: World) -> np.ndarray:
    """True trajectory (blue) against the believed one (red) in the world frame."""
    canvas = Canvas(world)
    canvas.polyline([(t.x_m, t.y_m) for t in record.truth], (220, 120, 30), 2)
    believed = [believed_to_world(record.start_pose, b.believed_x_m, b.believed_y_m) for b in record.beliefs]
    canvas.polyline(believed, (40, 40, 220), 2)
    errors = [math.hypot(bx - b.true_x_m, by - b.true_y_m) for (bx, by), b in zip(believed, record.beliefs,
                                                                                      strict=True)]
    canvas.text("blue: true trajectory   red: believed trajectory (believed frame placed at the true start)", 0)
    if errors:
        canvas.text(f"believed-pose error: mean {np.mean(errors):.2f} m, max {np.max(errors):.2f} m, "
                    f"final {errors[-1]:.2f} m", 1)
    return canvas.image


def draw_coverage(record: RunRecord) -> Figure:
    """Coverage of the ceiling against distance, where it crossed 90/95/99 %, and the way home if any."""
    from evaluation.charts import Curve, coverage_figure  # matplotlib only when a report is drawn

    xs = [t.distance_m for t in record.truth]
    ceiling = coverage_ceiling(record.truth) or 1.0
    ys = [t.coverage_fraction / ceiling for t in record.truth]
    split = len(xs)
    marks: list[tuple[float, str]] = []
    if record.home_from_distance_m is not None:
        split = next((i for i, x in enumerate(xs) if x >= record.home_from_distance_m), len(xs))
        marks.append((record.home_from_distance_m, "way home begins"))
    curves = [Curve(xs[:split], ys[:split], f"{record.parameters.get('planner', '')} exploration".strip())]
    if split < len(xs):
        curves.append(Curve(xs[max(0, split - 1):], ys[max(0, split - 1):], "way home", colour="0.45", style="--"))
    return coverage_figure(curves, title=f"{record.world}: lidar coverage against distance", mark_guides=True,
                           marks=marks, ylabel=f"coverage of the ceiling ({ceiling * 100:.2f} % of the reachable area)")


