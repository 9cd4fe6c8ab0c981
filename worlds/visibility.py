"""What a 2-D lidar sees of a world's low band, and the coverage ceiling of a reachable area.

The lidar model is the simulator's: beams start at the robot centre and stop at the first
cell-edge segment of the low band (``worlds.maps.boundary_segments``, the segments the simulator's
physics is built of, cast with the same ``RayCaster``); a beam with no return counts up to the
range. What one scan sees is the polygon of its beam end points, filled into the map grid with
OpenCV (``scan_polygon`` + ``fill_polygon``): the simulator's coverage and every user of this
module rasterise it the same way.

The *coverage ceiling* of a reachable area is what scans from every reachable point would see.
``CeilingBuilder`` approximates it by the union of scans from a lattice of reachable centres: one
centre per ``spacing_m`` block (the one nearest the block's middle, so a passage narrower than the
lattice still gets a point), each scan turned by a golden-ratio share of the beam spacing so that
the beams of neighbouring points interleave. It can be advanced a few points at a time.

Pure apart from the pymunk space ``StaticScene`` owns (no files, no clock).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pymunk

from worlds.maps import BoolArray, FloatArray, World, boundary_segments
from worlds.raycast import RayCaster
from worlds.reachability import Reach

SHIFT = 4
"""Fractional bits of the polygon vertices given to ``cv2.fillPoly``."""

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


class StaticScene:
    """The low band of a world as lidar-visible segments (no robot, no scenario obstacles).

    Args:
        world: The world.
        beam_count: Beams per scan, spread evenly over 360 degrees from the robot's heading.
        range_max_m: Lidar range, metres.
    """

    def __init__(self, world: World, *, beam_count: int = 360, range_max_m: float = 12.0):
        self.world = world
        self.range_max_m = range_max_m
        self.angles_rad: FloatArray = np.arange(beam_count, dtype=np.float64) * (2.0 * math.pi / beam_count)
        self.space = pymunk.Space()
        origin = (world.origin_x_m, world.origin_y_m)
        segments, _ = boundary_segments(world.solid, res=world.resolution_m, origin=origin)
        self.space.add(*[pymunk.Segment(self.space.static_body, (x0, y0), (x1, y1), 0.0)
                         for x0, y0, x1, y1 in segments.tolist()])
        self._caster = RayCaster(self.space, pymunk.ShapeFilter())

    def ranges(self, x_m: float, y_m: float, yaw_rad: float = 0.0) -> FloatArray:
        """Exact distance per beam to the first segment, ``inf`` when none within range, shape (beams,)."""
        angles = self.angles_rad + yaw_rad
        rmax = self.range_max_m
        n = angles.shape[0]
        ex = (x_m + rmax * np.cos(angles)).tolist()
        ey = (y_m + rmax * np.sin(angles)).tolist()
        alpha, _, _, _ = self._caster.cast([x_m] * n, [y_m] * n, ex, ey)
        return alpha * rmax

    def polygon(self, x_m: float, y_m: float, yaw_rad: float = 0.0) -> np.ndarray:
        """The visibility polygon of a scan from ``(x, y)`` (see ``scan_polygon``)."""
        return scan_polygon(self.world, x_m, y_m, self.angles_rad + yaw_rad, self.ranges(x_m, y_m, yaw_rad),
                            self.range_max_m)


def scan_polygon(world: World, x_m: float, y_m: float, angles_rad: FloatArray, ranges_m: FloatArray,
                 range_max_m: float) -> np.ndarray:
    """The beam end points of one scan as ``cv2.fillPoly`` vertices of the map image.

    Args:
        world: The map.
        x_m: Lidar x, world frame.
        y_m: Lidar y.
        angles_rad: World-frame beam angles, shape (n,).
        ranges_m: Exact ranges, shape (n,), ``inf`` for no return (counted up to the range).
        range_max_m: Lidar range.

    Returns:
        Shape (n, 2) int32 ``(column, row)`` image coordinates with ``SHIFT`` fractional bits.
    """
    r = np.minimum(ranges_m, range_max_m)
    px = x_m + r * np.cos(angles_rad)
    py = y_m + r * np.sin(angles_rad)
    scale = float(1 << SHIFT)
    cols = ((px - world.origin_x_m) / world.resolution_m - 0.5) * scale
    rows = ((world.shape[0] - (py - world.origin_y_m) / world.resolution_m) - 0.5) * scale
    return np.round(np.stack([cols, rows], axis=1)).astype(np.int32)


def fill_polygon(mask: np.ndarray, polygon: np.ndarray) -> None:
    """Set the cells of ``mask`` (uint8, the map's shape) inside ``polygon`` to 1."""
    cv2.fillPoly(mask, [polygon], 1, lineType=cv2.LINE_8, shift=SHIFT)


def polygon_window(shape: tuple[int, int], polygon: np.ndarray) -> tuple[int, int, np.ndarray]:
    """The cells inside ``polygon``, drawn in its bounding box only (fast on big maps).

    Returns:
        ``(row0, col0, cells)``: the box's top-left cell and a uint8 mask of the box (1 inside), which
        may be empty when the polygon lies outside the map.
    """
    lo = np.maximum(np.floor(polygon.min(axis=0) / (1 << SHIFT)).astype(np.int64) - 1, 0)
    hi = np.minimum(np.ceil(polygon.max(axis=0) / (1 << SHIFT)).astype(np.int64) + 2, [shape[1], shape[0]])
    c0, r0 = int(lo[0]), int(lo[1])
    c1, r1 = int(hi[0]), int(hi[1])
    cells = np.zeros((max(0, r1 - r0), max(0, c1 - c0)), np.uint8)
    if cells.size:
        offset = np.array([c0 << SHIFT, r0 << SHIFT], dtype=np.int32)
        cv2.fillPoly(cells, [polygon - offset], 1, lineType=cv2.LINE_8, shift=SHIFT)
    return r0, c0, cells


def lattice(centres: BoolArray, spacing_cells: int, prefer: np.ndarray | None = None) -> np.ndarray:
    """One centre cell per ``spacing_cells`` block: the one nearest the block's middle.

    Args:
        centres: Cells that may be chosen, shape (rows, cols).
        spacing_cells: Block side, cells.
        prefer: Optional score per cell, same shape: a block's cells of the highest score win, then
            the one nearest the middle.

    Returns:
        Shape (n, 2) int64 ``(row, col)``, in block order (row-major).
    """
    rows, cols = np.nonzero(centres)
    if rows.size == 0:
        return np.zeros((0, 2), np.int64)
    k = max(1, int(spacing_cells))
    mid = (k - 1) / 2.0
    block = (rows // k) * (centres.shape[1] // k + 1) + cols // k
    off = (rows % k - mid) ** 2 + (cols % k - mid) ** 2
    rank = -np.asarray(prefer)[rows, cols] if prefer is not None else np.zeros(rows.size)
    order = np.lexsort((cols, rows, off, rank, block))
    first = np.ones(order.size, bool)
    first[1:] = block[order][1:] != block[order][:-1]
    pick = order[first]
    return np.stack([rows[pick], cols[pick]], axis=1).astype(np.int64)


def lattice_yaw(index: int, increment_rad: float) -> float:
    """The scan heading of lattice point ``index``: a golden-ratio share of the beam spacing."""
    return ((index * _GOLDEN) % 1.0) * increment_rad


class CeilingBuilder:
    """The union of scans from a lattice of a reachable area's centres, a few points at a time.

    Args:
        world: The world.
        reach: The reachable area (``worlds.reachability``).
        spacing_m: Lattice spacing, metres.
        beam_count: Beams per scan.
        range_max_m: Lidar range.
    """

    def __init__(self, world: World, reach: Reach, *, spacing_m: float = 0.25, beam_count: int = 360,
                 range_max_m: float = 12.0):
        self.world = world
        self.reach = reach
        self.scene = StaticScene(world, beam_count=beam_count, range_max_m=range_max_m)
        self.points = lattice(reach.centres, max(1, int(round(spacing_m / world.resolution_m))))
        self.seen = np.zeros(world.shape, np.uint8)
        self.next_index = 0
        self._increment = 2.0 * math.pi / beam_count

    @property
    def done(self) -> bool:
        """Whether every lattice point has been scanned."""
        return self.next_index >= len(self.points)

    def advance(self, count: int | None = None) -> bool:
        """Scan the next ``count`` lattice points (all if None); returns ``done``."""
        end = len(self.points) if count is None else min(len(self.points), self.next_index + count)
        for i in range(self.next_index, end):
            r, c = self.points[i]
            x, y = self.world.cell_center(int(r), int(c))
            fill_polygon(self.seen, self.scene.polygon(x, y, lattice_yaw(i, self._increment)))
        self.next_index = end
        return self.done

    def mask(self) -> BoolArray:
        """Reachable cells some scan of the lattice saw (complete only once ``done``)."""
        return (self.seen != 0) & self.reach.area
