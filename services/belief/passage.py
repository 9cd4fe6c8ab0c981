"""Where the robot's body fits, on the visibility grid: seen free cells with the robot's clearance.

Pure: numpy and OpenCV only. The place graph's transitions and the frontier links must agree with
the building's real openings: a 0.8 m door, or any gap the body fits through with a few centimetres
to spare. The sector free distances (one number per 30-degree wedge) cannot resolve a door seen at
an angle, so the grid decides: a cell is *passable* when it was seen, is not occupied, and its
centre is at least ``radius + spare - cell / 2`` from the centre of every occupied cell (the exact
Euclidean distance, by a dilation with the disc of the nearer offsets; the half cell is the
rasterisation's uncertainty: a wall's cell centre lies up to half a cell behind or in front of the
surface the beam hit). With the defaults (0.22 m radius, 0.04 m spare, 0.05 m cells) every gap of
0.52 m or more is passable and none narrower than about 0.47 m (the motion controller needs about
0.49 m). A segment is clear when every sample along it, every half cell, is passable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from services.belief.graph import BoolArray, FloatArray
from services.belief.raycast import segments_clear
from services.belief.visibility import VisibilityGrid


@dataclass(frozen=True, slots=True)
class Passage:
    """The passable cells of one grid, over the window of its seen cells.

    Attributes:
        ok: Shape (rows, cols) of the window, True where the robot's disc fits.
        row0: Grid row of the window's first row.
        col0: Grid column of the window's first column.
        origin_x_m: The grid's origin x, metres.
        origin_y_m: The grid's origin y, metres.
        cell_m: The grid's cell side, metres.
    """

    ok: BoolArray
    row0: int
    col0: int
    origin_x_m: float
    origin_y_m: float
    cell_m: float

    def at(self, x_m: FloatArray, y_m: FloatArray) -> BoolArray:
        """Whether each point is on a passable cell (False outside the window)."""
        rows = np.floor((np.asarray(y_m) - self.origin_y_m) / self.cell_m).astype(np.int64) - self.row0
        cols = np.floor((np.asarray(x_m) - self.origin_x_m) / self.cell_m).astype(np.int64) - self.col0
        h, w = self.ok.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        out = np.zeros(np.shape(rows), dtype=bool)
        out[inside] = self.ok[rows[inside], cols[inside]]
        return out

    def clear_many(self, x_m: float, y_m: float, offsets: FloatArray, *, skip_m: float = 0.0) -> BoolArray:
        """Whether the segment from ``(x_m, y_m)`` to each ``(x_m, y_m) + offset`` is passable.

        Args:
            x_m: Start x, metres.
            y_m: Start y, metres.
            offsets: Shape (M, 2), metres.
            skip_m: Samples this close to the start are not checked (the robot stands there: its
                believed position may sit a little inside the clearance of a wall).

        Returns:
            Shape (M,).
        """
        offsets = np.ascontiguousarray(offsets, dtype=np.float64).reshape(-1, 2)
        return segments_clear(self.ok, self.row0, self.col0, self.origin_x_m, self.origin_y_m, self.cell_m,
                              float(x_m), float(y_m), offsets, float(skip_m))

    def clear(self, a_xy: tuple[float, float], b_xy: tuple[float, float], *, skip_m: float = 0.0) -> bool:
        """Whether the segment ``a``-``b`` is passable (see ``clear_many``)."""
        offset = np.array([[b_xy[0] - a_xy[0], b_xy[1] - a_xy[1]]])
        return bool(self.clear_many(a_xy[0], a_xy[1], offset, skip_m=skip_m)[0])


SPARE_M = 0.04
"""What the body needs beyond its radius to pass, metres (``passage``'s default ``spare_m``)."""


def passage_margin(radius_m: float, cell_m: float) -> int:
    """Cells the window of ``passage`` reaches beyond the seen cells."""
    return int(math.ceil(radius_m / cell_m)) + 1


def clearance_cells(radius_m: float, cell_m: float, spare_m: float = SPARE_M) -> int:
    """How far (cells, each axis) an occupied cell makes others impassable: a cell's value depends on no farther one.

    The half side of the disc ``_near_occupied`` dilates by (0 when the disc is empty).

    Examples:
        >>> clearance_cells(0.22, 0.05)  # 0.235 m: offsets up to 4 cells (0.20 m) are nearer
        4
    """
    disc = _disc(radius_m + spare_m - 0.5 * cell_m, cell_m)
    rows = np.flatnonzero(disc.any(axis=1))
    return 0 if rows.size == 0 else (disc.shape[0] - 1) // 2 - int(rows[0])


def free_cells(grid: VisibilityGrid, box: tuple[int, int, int, int], radius_m: float,
               spare_m: float = SPARE_M) -> BoolArray:
    """The passable cells of the box ``(row0, row1, col0, col1)`` of ``grid``, from its cells alone.

    Exact for the cells at least ``clearance_cells`` inside the box (and those at the grid's border).
    """
    r0, r1, c0, c1 = box
    seen = grid.seen[r0:r1, c0:c1]
    occupied = grid.occ[r0:r1, c0:c1] > 0
    free = seen & ~occupied
    if occupied.any():
        free &= ~_near_occupied(occupied, radius_m + spare_m - 0.5 * grid.cell_m, grid.cell_m)
    return free


def passage(grid: VisibilityGrid, *, radius_m: float, spare_m: float = SPARE_M) -> Passage:
    """The passable cells of ``grid`` for a disc of ``radius_m`` (see the module docstring).

    Examples:
        >>> g = VisibilityGrid.empty(0.0, 0.0, extent_m=4.0, cell_m=0.1)
        >>> import numpy as np
        >>> seen = np.ones(g.shape, dtype=bool); occ = np.zeros(g.shape, dtype=np.int8); occ[:, 20] = 2
        >>> p = passage(VisibilityGrid(seen, occ, g.origin_x_m, g.origin_y_m, 0.1), radius_m=0.22, spare_m=0.0)
        >>> bool(p.at(np.array([-0.5]), np.array([0.0]))[0]), bool(p.at(np.array([0.08]), np.array([0.0]))[0])
        (True, False)
    """
    seen_rows = np.flatnonzero(grid.seen.any(axis=1))
    if seen_rows.size == 0:
        return Passage(np.zeros((0, 0), dtype=bool), 0, 0, grid.origin_x_m, grid.origin_y_m, grid.cell_m)
    seen_cols = np.flatnonzero(grid.seen.any(axis=0))
    h, w = grid.shape
    margin = passage_margin(radius_m, grid.cell_m)
    r0, r1 = max(0, int(seen_rows[0]) - margin), min(h, int(seen_rows[-1]) + margin + 1)
    c0, c1 = max(0, int(seen_cols[0]) - margin), min(w, int(seen_cols[-1]) + margin + 1)
    return Passage(free_cells(grid, (r0, r1, c0, c1), radius_m, spare_m), r0, c0, grid.origin_x_m,
                   grid.origin_y_m, grid.cell_m)


def _near_occupied(occupied: BoolArray, clearance_m: float, cell_m: float) -> BoolArray:
    """Cells whose centre is closer than ``clearance_m`` to the centre of an occupied cell.

    ``distance_transform_edt(~occupied) * cell_m < clearance_m``, computed as a dilation by the disc of
    the offsets closer than the clearance (the same float comparison, so the same cells): OpenCV's
    dilation is about ten times faster than the exact transform on the windows of a big building.
    """
    disc = _disc(clearance_m, cell_m)
    if not disc.any():
        return np.zeros_like(occupied)
    return cv2.dilate(occupied.astype(np.uint8), disc.astype(np.uint8), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0).astype(bool)


def _disc(clearance_m: float, cell_m: float) -> BoolArray:
    """The offsets whose centre is nearer than ``clearance_m`` (a square of side ``2 ceil(clearance / cell) + 1``)."""
    k = max(0, int(math.ceil(clearance_m / cell_m)))
    d = np.arange(-k, k + 1, dtype=np.float64)
    return np.sqrt(d[:, None] ** 2 + d[None, :] ** 2) * cell_m < clearance_m
