"""What one lidar sweep saw: the polygon of its beams' end points, as the cells of a grid.

One implementation for every grid a service builds from scans (the belief's visibility grid, the
frontier baseline's log-odds grid). The simulator's coverage, the truth, fills the same polygon on
the map image (``worlds.visibility``).

Beams 1 degree apart are 0.17 m apart at 10 m: ray tracing each beam leaves most cells between two
far beams untouched. A map made while driving (many scans a second) has no such holes; a robot
that looks once per decision keeps them, and each hole's edge is a frontier into space the sweep
plainly saw. The sweep saw everything inside the polygon of its end points, taken in angle order:
each cell there is free or is the obstacle that ended a beam. A sweep narrower than a circle (its
largest angle gap more than three times the typical one) is a fan, closed at the sensor.

Pure: numpy and OpenCV's polygon fill, no state.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

SHIFT = 4
"""Fractional bits of the polygon's vertices (``cv2.fillPoly``)."""
FAN_GAP = 3.0
"""A sweep whose largest angle gap is over this many times the median gap is a fan (closed at the sensor)."""


def sweep_cells(shape: tuple[int, int], *, origin_x_m: float, origin_y_m: float, cell_m: float, x_m: float,
                y_m: float, angles_rad: npt.NDArray[np.float64],
                ranges_m: npt.NDArray[np.float64]) -> tuple[int, int, npt.NDArray[np.bool_]] | None:
    """The cells of a grid inside one sweep's polygon, drawn in the polygon's bounding box only.

    Args:
        shape: ``(rows, columns)`` of the grid; row = y, column = x, cell ``[0, 0]`` has its lower-left
            corner at the origin.
        origin_x_m: x of that corner, metres.
        origin_y_m: y of that corner, metres.
        cell_m: Cell side, metres.
        x_m: Sensor x, in the grid's frame, metres.
        y_m: Sensor y, metres.
        angles_rad: Beam angles in the grid's frame, shape (beams,), any order.
        ranges_m: Where each beam ended (its return, or the range it was traced to), shape (beams,).

    Returns:
        ``(row0, col0, inside)``: the box's first cell and a mask of the box, True inside the polygon;
        None for fewer than three beams or a polygon off the grid.
    """
    if angles_rad.size < 3:
        return None
    order = np.argsort(angles_rad, kind="stable")
    a, r = angles_rad[order], ranges_m[order]
    u = (x_m + r * np.cos(a) - origin_x_m) / cell_m - 0.5
    v = (y_m + r * np.sin(a) - origin_y_m) / cell_m - 0.5
    gaps = np.diff(np.concatenate([a, a[:1] + 2 * math.pi]))
    if gaps.max() > FAN_GAP * float(np.median(gaps)):
        at = int(np.argmax(gaps)) + 1
        su, sv = (x_m - origin_x_m) / cell_m - 0.5, (y_m - origin_y_m) / cell_m - 0.5
        u = np.concatenate([u[at:], u[:at], [su]])
        v = np.concatenate([v[at:], v[:at], [sv]])
    h, w = shape
    c0, c1 = max(0, int(math.floor(u.min()))), min(w, int(math.ceil(u.max())) + 1)
    r0, r1 = max(0, int(math.floor(v.min()))), min(h, int(math.ceil(v.max())) + 1)
    if c1 <= c0 or r1 <= r0:
        return None
    scale = float(1 << SHIFT)
    vertices = np.round(np.stack([(u - c0) * scale, (v - r0) * scale], axis=1)).astype(np.int32)
    patch = np.zeros((r1 - r0, c1 - c0), np.uint8)
    cv2.fillPoly(patch, [vertices], 1, lineType=cv2.LINE_8, shift=SHIFT)
    return r0, c0, patch.astype(bool)
