"""Lidar coverage (ground truth): which free cells of the map the lidar has seen within range.

Each scan's visibility polygon (the beam end points clipped to the range, around the robot) is
filled into a "seen" mask with OpenCV; coverage is the seen free area. One ``fillPoly`` per scan
instead of ray marching keeps this far below a millisecond on the shipped maps. Pure.
"""

from __future__ import annotations

import cv2
import numpy as np

from worlds.maps import FloatArray, World

_SHIFT = 4


class Coverage:
    """Accumulated lidar coverage over a world's free cells.

    Args:
        world: The world (its low-band free cells are what can be covered).
        range_max_m: Lidar range; beams with no return count up to it.
    """

    def __init__(self, world: World, range_max_m: float):
        self.world = world
        self.range_max_m = range_max_m
        self.seen = np.zeros(world.shape, dtype=np.uint8)
        self._free = world.free
        self.free_cells = int(np.count_nonzero(self._free))
        self.covered_cells = 0

    @property
    def covered_m2(self) -> float:
        """Seen free area, m²."""
        return self.covered_cells * self.world.resolution_m**2

    @property
    def fraction(self) -> float:
        """Seen share of the free area, in [0, 1]."""
        return self.covered_cells / self.free_cells if self.free_cells else 0.0

    def add_scan(self, x_m: float, y_m: float, angles_rad: FloatArray, true_ranges: FloatArray) -> None:
        """Mark the region seen by one scan from ``(x, y)``.

        Args:
            x_m: Lidar x, m.
            y_m: Lidar y, m.
            angles_rad: World-frame beam angles, shape (n,).
            true_ranges: Exact ranges, shape (n,), ``inf`` for no return (counted up to the range).
        """
        w = self.world
        r = np.minimum(true_ranges, self.range_max_m)
        px = x_m + r * np.cos(angles_rad)
        py = y_m + r * np.sin(angles_rad)
        scale = float(1 << _SHIFT)
        cols = ((px - w.origin_x_m) / w.resolution_m - 0.5) * scale
        rows = ((w.shape[0] - (py - w.origin_y_m) / w.resolution_m) - 0.5) * scale
        poly = np.round(np.stack([cols, rows], axis=1)).astype(np.int32)
        cv2.fillPoly(self.seen, [poly], 1, lineType=cv2.LINE_8, shift=_SHIFT)
        self.covered_cells = int(np.count_nonzero(self.seen & self._free))

    def load(self, seen: np.ndarray) -> None:
        """Replace the seen mask with a saved one of the same shape (a restarted simulator).

        Raises:
            ValueError: the mask has another shape than the world.
        """
        if seen.shape != self.seen.shape:
            raise ValueError(f"coverage mask of shape {seen.shape}, expected {self.seen.shape}")
        self.seen[:] = seen != 0
        self.covered_cells = int(np.count_nonzero(self.seen & self._free))
