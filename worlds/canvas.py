"""Shapes in metres and the two-band canvas that generated worlds are drawn on.

A generated world is built from axis-aligned boxes, discs and bars (thick segments) in a frame
whose origin is the lower-left corner of the image, x to the right and y up. ``Canvas`` holds the
low band (0.05–0.30 m: robot body, lidar) and the tall band (0.05–2.0 m: camera) as uint8 grids in
image orientation (row 0 at the top), 1 where solid. Drawing uses numpy slices and OpenCV, never a
loop over pixels.

Pure: no files, no randomness.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

U8Array = npt.NDArray[np.uint8]
_SHIFT = 4
_SUB = float(1 << _SHIFT)


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned rectangle ``[x0, x1] x [y0, y1]``, metres."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        """Extent along x, m."""
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        """Extent along y, m."""
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        """Area, m²."""
        return max(0.0, self.width) * max(0.0, self.height)

    @property
    def centre(self) -> tuple[float, float]:
        """Centre ``(x, y)``, m."""
        return ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)

    def inset(self, d_m: float) -> Box:
        """The box shrunk by ``d_m`` on every side (grown if negative)."""
        return Box(self.x0 + d_m, self.y0 + d_m, self.x1 - d_m, self.y1 - d_m)

    def overlaps(self, other: Box, gap_m: float = 0.0) -> bool:
        """Whether the two boxes, one grown by ``gap_m``, share interior points."""
        return (self.x0 - gap_m < other.x1 and other.x0 < self.x1 + gap_m
                and self.y0 - gap_m < other.y1 and other.y0 < self.y1 + gap_m)

    def contains(self, other: Box, tol_m: float = 1e-9) -> bool:
        """Whether ``other`` lies inside this box."""
        return (other.x0 >= self.x0 - tol_m and other.x1 <= self.x1 + tol_m
                and other.y0 >= self.y0 - tol_m and other.y1 <= self.y1 + tol_m)


@dataclass(frozen=True, slots=True)
class Disc:
    """A disc of centre ``(x, y)`` and radius ``r``, metres."""

    x: float
    y: float
    r: float


@dataclass(frozen=True, slots=True)
class Bar:
    """A thick segment from ``(x0, y0)`` to ``(x1, y1)``, drawn at least one cell wide, metres."""

    x0: float
    y0: float
    x1: float
    y1: float
    width: float


Shape = Box | Disc | Bar


def bounds(shapes: tuple[Shape, ...] | list[Shape]) -> Box:
    """The bounding box of some shapes (a zero box at the origin if there are none)."""
    if not shapes:
        return Box(0.0, 0.0, 0.0, 0.0)
    corners: list[tuple[float, float, float, float]] = []
    for s in shapes:
        match s:
            case Box():
                corners.append((s.x0, s.y0, s.x1, s.y1))
            case Disc():
                corners.append((s.x - s.r, s.y - s.r, s.x + s.r, s.y + s.r))
            case Bar():
                h = s.width / 2.0
                corners.append((min(s.x0, s.x1) - h, min(s.y0, s.y1) - h, max(s.x0, s.x1) + h, max(s.y0, s.y1) + h))
    return Box(min(c[0] for c in corners), min(c[1] for c in corners), max(c[2] for c in corners),
               max(c[3] for c in corners))


class Canvas:
    """The low and tall bands of a world being drawn, 1 where solid, row 0 at the top.

    Args:
        width_m: Image width, metres (rounded up to whole cells).
        height_m: Image height, metres.
        resolution_m: Cell size, metres.

    Examples:
        >>> c = Canvas(1.0, 0.5, resolution_m=0.1)
        >>> c.draw(Box(0.2, 0.1, 0.4, 0.3), 0)
        >>> int(c.low.sum()), c.low.shape
        (46, (5, 10))
    """

    def __init__(self, width_m: float, height_m: float, *, resolution_m: float = 0.05):
        self.resolution_m = resolution_m
        self.rows = int(math.ceil(height_m / resolution_m - 1e-9))
        self.cols = int(math.ceil(width_m / resolution_m - 1e-9))
        self.low: U8Array = np.ones((self.rows, self.cols), np.uint8)
        self.tall: U8Array = np.ones((self.rows, self.cols), np.uint8)

    def col(self, x_m: float) -> int:
        """The cell column whose left edge is nearest ``x_m``."""
        return int(math.floor(x_m / self.resolution_m + 0.5))

    def row(self, y_m: float) -> int:
        """The cell row whose top edge is nearest ``y_m`` (rows grow downwards)."""
        return self.rows - int(math.floor(y_m / self.resolution_m + 0.5))

    def window(self, box: Box) -> tuple[slice, slice]:
        """The ``(rows, cols)`` slices of the cells covered by ``box``, clipped, at least one cell each way."""
        c0, c1 = self.col(box.x0), self.col(box.x1)
        r0, r1 = self.row(box.y1), self.row(box.y0)
        c1, r1 = max(c1, c0 + 1), max(r1, r0 + 1)
        return (slice(max(r0, 0), min(r1, self.rows)), slice(max(c0, 0), min(c1, self.cols)))

    def draw(self, shape: Shape, value: int, *, low: bool = True, tall: bool = True) -> None:
        """Set the cells of ``shape`` to ``value`` (1 solid, 0 free) in the chosen bands."""
        for band, on in ((self.low, low), (self.tall, tall)):
            if on:
                draw_shape(band, shape, value, resolution_m=self.resolution_m)


def draw_shape(grid: U8Array, shape: Shape, value: int, *, resolution_m: float,
               offset_px: tuple[int, int] = (0, 0), full_rows: int | None = None) -> None:
    """Draw one shape into ``grid`` (a whole band, or a window of one at ``offset_px`` = (row, col)).

    Args:
        grid: uint8 grid, modified in place.
        shape: The shape, metres in the band's frame.
        value: Cell value to write.
        resolution_m: Cell size, metres.
        offset_px: ``(row, col)`` of the window's top-left cell in the whole band.
        full_rows: Row count of the whole band (``grid``'s own if None).
    """
    rows = grid.shape[0] if full_rows is None else full_rows
    r_off, c_off = offset_px

    def cell_x(x_m: float) -> float:
        return x_m / resolution_m - c_off

    def cell_y(y_m: float) -> float:
        return rows - y_m / resolution_m - r_off

    match shape:
        case Box():
            c0, c1 = math.floor(cell_x(shape.x0) + 0.5), math.floor(cell_x(shape.x1) + 0.5)
            r0, r1 = math.floor(cell_y(shape.y1) + 0.5), math.floor(cell_y(shape.y0) + 0.5)
            c1, r1 = max(c1, c0 + 1), max(r1, r0 + 1)
            grid[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] = value
        case Disc():
            centre = (int(round((cell_x(shape.x) - 0.5) * _SUB)), int(round((cell_y(shape.y) - 0.5) * _SUB)))
            radius = max(int(round(shape.r / resolution_m * _SUB)), int(_SUB / 2))
            cv2.circle(grid, centre, radius, int(value), -1, cv2.LINE_8, _SHIFT)
        case Bar():
            a = (int(round((cell_x(shape.x0) - 0.5) * _SUB)), int(round((cell_y(shape.y0) - 0.5) * _SUB)))
            b = (int(round((cell_x(shape.x1) - 0.5) * _SUB)), int(round((cell_y(shape.y1) - 0.5) * _SUB)))
            thickness = int(round(shape.width / resolution_m))
            if thickness <= 1:
                # 4-connected: a diagonal one-cell line has no corner gaps a ray could slip through.
                cv2.line(grid, a, b, int(value), 1, cv2.LINE_4, _SHIFT)
            else:
                cv2.line(grid, a, b, int(value), thickness, cv2.LINE_8, _SHIFT)


@functools.lru_cache(maxsize=32)
def disc_kernel(threshold_px: float) -> U8Array:
    """Structuring element of the offsets ``(dy, dx)`` with ``dx² + dy² < threshold_px²`` (uint8, odd size)."""
    n = int(math.ceil(threshold_px))
    y, x = np.mgrid[-n:n + 1, -n:n + 1]
    kernel = ((x * x + y * y) < threshold_px * threshold_px).astype(np.uint8)
    kernel.setflags(write=False)
    return kernel


def clear_cells(solid: U8Array | npt.NDArray[np.bool_], radius_m: float, *,
                resolution_m: float) -> npt.NDArray[np.bool_]:
    """Cells where a disc of ``radius_m`` centred on the cell centre touches no solid cell.

    A cell counts when the Euclidean distance from its centre to every solid cell's centre is at least
    ``radius_m / resolution_m + 0.5`` cells (the nearest solid cell's edge is then at least ``radius_m``
    away): an erosion of the free cells by a disc, exactly the same set as thresholding an exact
    distance transform, and several times faster. Outside the grid counts as free.

    Args:
        solid: Solid mask (non-zero = solid), shape (rows, cols).
        radius_m: Disc radius, metres.
        resolution_m: Cell size, metres.

    Returns:
        Boolean mask, shape (rows, cols).
    """
    free = (np.asarray(solid) == 0).astype(np.uint8)
    kernel = disc_kernel(round(radius_m / resolution_m + 0.5, 9))
    return cv2.erode(free, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=1) > 0
