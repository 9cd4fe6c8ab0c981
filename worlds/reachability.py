"""The part of a world a disc robot can reach from its start, in map cells.

A robot of radius ``r`` can put its centre on a cell when no solid cell lies within ``r`` of the
cell centre's disc (``worlds.canvas.clear_cells``: the nearest solid cell's edge at least ``r``
away). The grid is surrounded by solid, as the simulator's physics treats it. The *centres* are
the 8-connected set of such cells that holds the start; the *reachable area* is every free cell
within ``r`` of a centre (the cells the robot's body covers, which its lidar sees too). Enclosed or
unreachable free cells belong to neither.

Pure: numpy, OpenCV and SciPy on arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from worlds.canvas import clear_cells, disc_kernel
from worlds.maps import BoolArray, World


@dataclass(frozen=True)
class Reach:
    """Where a disc robot can go from one start.

    Attributes:
        centres: Cells its centre can occupy, connected to the start (8-connectivity), shape (rows, cols).
        area: Free cells within the radius of a centre cell: the reachable area, same shape.
        start_cell: ``(row, col)`` of the centre cell the component was grown from.
        resolution_m: Cell size, metres.
    """

    centres: BoolArray
    area: BoolArray
    start_cell: tuple[int, int]
    resolution_m: float

    @property
    def area_m2(self) -> float:
        """Reachable area, m²."""
        return float(np.count_nonzero(self.area)) * self.resolution_m**2


def fitting_cells(solid: BoolArray, radius_m: float, resolution_m: float) -> BoolArray:
    """Cells where a disc of ``radius_m`` centred on the cell touches no solid cell (outside the grid is solid)."""
    padded = np.pad(np.asarray(solid, dtype=bool), 1, constant_values=True)
    return clear_cells(padded, radius_m, resolution_m=resolution_m)[1:-1, 1:-1]


def reachable_from(solid: BoolArray, start_cell: tuple[int, int], radius_m: float, *, resolution_m: float) -> Reach:
    """The centres and the reachable area of a disc robot starting at ``start_cell``.

    A start whose cell does not fit the disc (a robot placed against a wall) grows from the nearest
    cell that does. With no such cell anywhere, the area is the start's 4-connected free component
    and there are no centres.

    Args:
        solid: Low-band solid mask, shape (rows, cols).
        start_cell: ``(row, col)`` of the start.
        radius_m: Robot radius, metres.
        resolution_m: Cell size, metres.
    """
    solid = np.asarray(solid, dtype=bool)
    fits = fitting_cells(solid, radius_m, resolution_m)
    rows, cols = solid.shape
    r, c = start_cell
    inside = 0 <= r < rows and 0 <= c < cols
    if not fits.any():
        area = np.zeros(solid.shape, bool)
        if inside and not solid[r, c]:
            _, labels = cv2.connectedComponents((~solid).astype(np.uint8), connectivity=4)
            area = labels == labels[r, c]
        return Reach(np.zeros(solid.shape, bool), area, (r, c), resolution_m)
    if not (inside and fits[r, c]):
        _, (near_r, near_c) = ndimage.distance_transform_edt(~fits, return_indices=True)  # type: ignore[misc]
        rr, cc = min(max(r, 0), rows - 1), min(max(c, 0), cols - 1)
        r, c = int(near_r[rr, cc]), int(near_c[rr, cc])
    _, labels = cv2.connectedComponents(fits.astype(np.uint8), connectivity=8)
    centres = labels == labels[r, c]
    near = cv2.dilate(centres.astype(np.uint8), disc_kernel(radius_m / resolution_m + 1e-6)) > 0
    return Reach(centres, near & ~solid, (r, c), resolution_m)


def world_reach(world: World, x_m: float, y_m: float, radius_m: float) -> Reach:
    """``reachable_from`` on a world's low band from a world point."""
    return reachable_from(world.solid, world.cell_of(x_m, y_m), radius_m, resolution_m=world.resolution_m)
