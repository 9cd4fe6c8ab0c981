"""Exports of an exploration for other tools: the occupancy grid as a ROS map, the cognitive map as JSON.

- ``map.pgm`` + ``map.yaml``: the belief's final ``OccupancyGrid`` (what its lidar saw, believed
  frame) resampled into the **world frame** with the robot's true start pose (``world = start ∘
  believed``, as in ``report.believed_to_world``), as a trinary ROS ``map_server`` map (0 occupied,
  254 free, 205 unknown; origin yaw 0). ``cogmap explore --map map.yaml`` and Nav2's map server load it.
- ``cogmap.json``: the final ``MapSnapshot``: places with their poses in the believed and the world
  frame, visited flags and view ids, and every learned transition with its probability.

Pure functions, plus ``write_ros_map`` and ``write_cognitive_map`` which write the files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import yaml

from runtime.files import write_atomic
from schemas.belief import MapSnapshot, OccupancyGrid
from schemas.geometry import sector_mid

Pose = tuple[float, float, float]
FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL = 254, 0, 205


def grid_cells(grid: OccupancyGrid) -> npt.NDArray[np.int8]:
    """The cells of ``grid``, shape (height, width), row 0 the lowest y: -1 unknown, 0 free, 100 occupied."""
    return np.frombuffer(grid.data, dtype=np.int8).reshape(grid.height_cells, grid.width_cells)


def _is_axis_aligned(yaw_rad: float) -> bool:
    quarter = yaw_rad / (math.pi / 2.0)
    return abs(quarter - round(quarter)) < 1e-6


def grid_to_world(grid: OccupancyGrid, start: Pose, *, resolution_m: float | None = None
                  ) -> tuple[npt.NDArray[np.uint8], float, float, float]:
    """Resample a believed-frame grid into an axis-aligned world-frame map image (nearest cell).

    Args:
        grid: The belief's grid (believed frame), must not be empty.
        start: The robot's true start pose ``(x_m, y_m, yaw_rad)``, world frame: where the believed
            frame's origin lies.
        resolution_m: Cell size of the output; default the grid's, halved when the start yaw is not a
            multiple of 90° (so that rotated cells keep their shape).

    Returns:
        ``(image, origin_x_m, origin_y_m, resolution_m)``: a uint8 image in image orientation (row 0 the
        largest world y) with 254 free, 0 occupied, 205 unknown, and the world position of its
        lower-left corner.

    Raises:
        ValueError: the grid is empty.
    """
    if grid.width_cells == 0 or grid.height_cells == 0:
        raise ValueError("the occupancy grid is empty: nothing was seen")
    cells = grid_cells(grid)
    sx, sy, syaw = start
    c, s = math.cos(syaw), math.sin(syaw)
    res = resolution_m or (grid.cell_m if _is_axis_aligned(syaw) else grid.cell_m / 2.0)
    bx0, by0 = grid.origin_x_m, grid.origin_y_m
    bx1, by1 = bx0 + grid.width_cells * grid.cell_m, by0 + grid.height_cells * grid.cell_m
    corners = np.array([[bx0, by0], [bx1, by0], [bx0, by1], [bx1, by1]])
    wx = sx + c * corners[:, 0] - s * corners[:, 1]
    wy = sy + s * corners[:, 0] + c * corners[:, 1]
    x0, y0 = float(wx.min()), float(wy.min())
    cols = max(1, int(math.ceil((float(wx.max()) - x0) / res - 1e-9)))
    rows = max(1, int(math.ceil((float(wy.max()) - y0) / res - 1e-9)))
    # Centres of the output cells, row 0 the lowest y, then back into the believed frame.
    xs = x0 + (np.arange(cols) + 0.5) * res
    ys = y0 + (np.arange(rows) + 0.5) * res
    gx, gy = np.meshgrid(xs - sx, ys - sy)
    bx = c * gx + s * gy
    by = -s * gx + c * gy
    col = np.floor((bx - bx0) / grid.cell_m).astype(np.int64)
    row = np.floor((by - by0) / grid.cell_m).astype(np.int64)
    inside = (col >= 0) & (col < grid.width_cells) & (row >= 0) & (row < grid.height_cells)
    value = np.full((rows, cols), -1, np.int8)
    value[inside] = cells[row[inside], col[inside]]
    image = np.full((rows, cols), UNKNOWN_PIXEL, np.uint8)
    image[value == 0] = FREE_PIXEL
    image[value > 0] = OCCUPIED_PIXEL
    # A turned grid's bounding box is mostly unknown corners: keep the seen cells and one unknown cell around.
    seen_rows, seen_cols = np.flatnonzero((value >= 0).any(axis=1)), np.flatnonzero((value >= 0).any(axis=0))
    if seen_rows.size:
        r0, r1 = max(0, int(seen_rows[0]) - 1), min(rows, int(seen_rows[-1]) + 2)
        c0, c1 = max(0, int(seen_cols[0]) - 1), min(cols, int(seen_cols[-1]) + 2)
        image, x0, y0 = image[r0:r1, c0:c1], x0 + c0 * res, y0 + r0 * res
    return np.ascontiguousarray(image[::-1]), x0, y0, res


def write_ros_map(out_dir: Path, grid: OccupancyGrid, start: Pose, *, world: str, name: str = "map") -> Path:
    """Write ``NAME.pgm`` and ``NAME.yaml`` (world frame, trinary) into ``out_dir``; returns the yaml path.

    Raises:
        ValueError: the grid is empty.
        OSError: a file cannot be written.
    """
    image, x0, y0, res = grid_to_world(grid, start)
    ok, pgm = cv2.imencode(".pgm", image)
    if not ok:
        raise OSError(f"could not encode {name}.pgm")
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / f"{name}.pgm", pgm.tobytes())
    fields = {"image": f"{name}.pgm", "mode": "trinary", "resolution": round(res, 6),
              "origin": [round(x0, 4), round(y0, 4), 0.0], "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}
    header = (f"# What cogmap's lidar saw exploring {world} (the belief's occupancy grid at step {grid.step}).\n"
              "# Frame: the WORLD (map) frame. The belief's grid is in its believed frame; it was placed with\n"
              f"# the robot's true start pose x={start[0]:.3f} m, y={start[1]:.3f} m, yaw={start[2]:.4f} rad and\n"
              "# resampled. Trinary: 0 occupied, 254 free, 205 unknown. Loads with 'cogmap explore --map' and\n"
              "# Nav2's map_server.\n")
    body = yaml.safe_dump(fields, sort_keys=False, default_flow_style=None)
    write_atomic(out_dir / f"{name}.yaml", (header + body).encode())
    return out_dir / f"{name}.yaml"


def cognitive_map(snapshot: MapSnapshot, start: Pose, *, world: str) -> dict[str, Any]:
    """The cognitive map as a JSON-able dict: places in both frames and the learned transitions.

    Actions ``0 .. action_count - 2`` are yaw sectors of the believed frame (sector ``k`` heads
    ``(k + 0.5) * 2π / (action_count - 1)``); ``to_place_id`` -1 means BLOCKED (the move leaves the
    robot where it was).
    """
    sx, sy, syaw = start
    c, s = math.cos(syaw), math.sin(syaw)
    sectors = snapshot.action_count - 1
    places = [{
        "place_id": p.place_id,
        "believed": {"x_m": round(p.x_m, 4), "y_m": round(p.y_m, 4)},
        "world": {"x_m": round(sx + c * p.x_m - s * p.y_m, 4), "y_m": round(sy + s * p.x_m + c * p.y_m, 4)},
        "visited": p.visited, "view_id": p.view_id, "view_confidence": round(p.view_confidence, 4),
        "novelty_m2": p.novelty_m2,
    } for p in snapshot.places]
    transitions = [{
        "from_place_id": e.from_place_id, "action": e.action,
        "heading_believed_rad": round(sector_mid(e.action, sectors), 6) if e.action < sectors else None,
        "to_place_id": e.to_place_id, "blocked": e.to_place_id < 0,
        "probability": round(e.probability, 6), "count": round(e.count, 4),
    } for e in snapshot.edges]
    return {
        "world": world,
        "frames": {
            "believed": "the belief's own frame: the odometry frame at the first observation (the start is (0, 0, 0))",
            "world": "the simulator's map frame; world = start_pose_world ∘ believed",
        },
        "start_pose_world": {"x_m": sx, "y_m": sy, "yaw_rad": syaw},
        "seq": snapshot.seq, "action_count": snapshot.action_count, "step_m": snapshot.step_m,
        "influence_radius_m": snapshot.influence_radius_m,
        "places": places, "transitions": transitions,
    }


def write_cognitive_map(path: Path, snapshot: MapSnapshot, start: Pose, *, world: str) -> None:
    """Write ``cognitive_map`` as JSON to ``path`` (atomically)."""
    write_atomic(path, (json.dumps(cognitive_map(snapshot, start, world=world), indent=1) + "\n").encode())
