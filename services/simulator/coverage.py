"""Lidar coverage (ground truth): how much of the area reachable from the start the lidar has seen.

The measure (``ARCHITECTURE.md``, "Coverage"): the denominator is the area a disc of the robot's
radius can reach from the start (``worlds.reachability``: the cells its centre can occupy,
connected to the start, plus every free cell within its radius of them), so a map's enclosed or
unreachable free cells count for nothing. Each scan's visibility polygon (the beam end points
clipped to the range) is filled into a "seen" mask with OpenCV (``worlds.visibility``), drawn in
the polygon's bounding box only; coverage is the seen share of the reachable area.

The *ceiling* is what scans from every reachable point would see (``worlds.visibility.CeilingBuilder``:
a lattice of reachable centres), united with what the robot has seen, so coverage never exceeds
it. It is expensive to compute, so it is given to ``Coverage`` from outside (the adapter caches it).
Pure.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import numpy as np

from worlds.maps import BoolArray, FloatArray, World
from worlds.reachability import Reach, world_reach
from worlds.visibility import polygon_window, scan_polygon


class Coverage:
    """Accumulated lidar coverage over the area reachable from a start.

    Args:
        world: The world (its low band).
        range_max_m: Lidar range; beams with no return count up to it.
        start_xy_m: The robot's true start position (the reachable area grows from there).
        radius_m: The robot's radius.
    """

    def __init__(self, world: World, range_max_m: float, *, start_xy_m: tuple[float, float], radius_m: float):
        self.world = world
        self.range_max_m = range_max_m
        self.radius_m = radius_m
        self.seen = np.zeros(world.shape, dtype=np.uint8)
        self.reach = world_reach(world, start_xy_m[0], start_xy_m[1], radius_m)
        self._area = self.reach.area
        self.reachable_cells = int(np.count_nonzero(self._area))
        self.covered_cells = 0
        self.ceiling: BoolArray | None = None
        self._ceiling_cells = 0
        self._beyond_ceiling = 0  # seen reachable cells the ceiling's lattice missed
        self.on_new: Callable[[int, int, np.ndarray], None] | None = None
        """Called with ``(row0, col0, cells)`` after each scan: the reachable cells it saw first (a fleet's union)."""

    def set_start(self, x_m: float, y_m: float) -> None:
        """Grow the reachable area from another start (a restored run); the ceiling is dropped."""
        self.reach = world_reach(self.world, x_m, y_m, self.radius_m)
        self._area = self.reach.area
        self.reachable_cells = int(np.count_nonzero(self._area))
        self.ceiling = None
        self._recount()

    @property
    def reachable_m2(self) -> float:
        """The reachable area, m²."""
        return self.reachable_cells * self.world.resolution_m**2

    @property
    def covered_m2(self) -> float:
        """Seen reachable area, m²."""
        return self.covered_cells * self.world.resolution_m**2

    @property
    def fraction(self) -> float:
        """Seen share of the reachable area, in [0, 1]."""
        return self.covered_cells / self.reachable_cells if self.reachable_cells else 0.0

    @property
    def ceiling_fraction(self) -> float | None:
        """Share of the reachable area a scan from some reachable point sees (None until given)."""
        if self.ceiling is None or not self.reachable_cells:
            return None
        return min(1.0, (self._ceiling_cells + self._beyond_ceiling) / self.reachable_cells)

    def set_ceiling(self, mask: BoolArray) -> None:
        """Use ``mask`` (the map's shape: cells a lattice scan saw) as the ceiling.

        Raises:
            ValueError: the mask has another shape than the world.
        """
        if mask.shape != self.seen.shape:
            raise ValueError(f"ceiling mask of shape {mask.shape}, expected {self.seen.shape}")
        self.ceiling = np.asarray(mask, dtype=bool) & self._area
        self._ceiling_cells = int(np.count_nonzero(self.ceiling))
        self._recount()

    def add_scan(self, x_m: float, y_m: float, angles_rad: FloatArray, true_ranges: FloatArray, *,
                 fan: bool = False) -> None:
        """Mark the region seen by one scan from ``(x, y)``.

        Args:
            x_m: Lidar x, m.
            y_m: Lidar y, m.
            angles_rad: World-frame beam angles, shape (n,).
            true_ranges: Exact ranges, shape (n,), ``inf`` for no return (counted up to the range).
            fan: The beams span less than a full turn: the polygon is closed through the lidar
                (what lies behind it was not seen), not by a chord from the last beam to the first.
        """
        polygon = scan_polygon(self.world, x_m, y_m, angles_rad, true_ranges, self.range_max_m)
        if fan:
            apex = scan_polygon(self.world, x_m, y_m, np.zeros(1), np.zeros(1), self.range_max_m)
            polygon = np.concatenate([apex, polygon])
        r0, c0, cells = polygon_window(self.seen.shape, polygon)
        if not cells.size:
            return
        h, w = cells.shape
        window = self.seen[r0:r0 + h, c0:c0 + w]
        new = (cells != 0) & (window == 0)
        window |= cells
        new &= self._area[r0:r0 + h, c0:c0 + w]
        self.covered_cells += int(np.count_nonzero(new))
        if self.on_new is not None:
            self.on_new(r0, c0, new)
        if self.ceiling is not None:
            self._beyond_ceiling += int(np.count_nonzero(new & ~self.ceiling[r0:r0 + h, c0:c0 + w]))

    def load(self, seen: np.ndarray) -> None:
        """Replace the seen mask with a saved one of the same shape (a restarted simulator).

        Raises:
            ValueError: the mask has another shape than the world.
        """
        if seen.shape != self.seen.shape:
            raise ValueError(f"coverage mask of shape {seen.shape}, expected {self.seen.shape}")
        self.seen[:] = seen != 0
        self._recount()

    def _recount(self) -> None:
        seen = self.seen != 0
        self.covered_cells = int(np.count_nonzero(seen & self._area))
        self._beyond_ceiling = 0 if self.ceiling is None else int(np.count_nonzero(seen & self._area & ~self.ceiling))


CEILING_VERSION = 1
"""Bump when the ceiling's computation changes: cached ceilings of another version are not used."""


def ceiling_key(world: World, reach: Reach, *, spacing_m: float, beam_count: int, range_max_m: float) -> str:
    """A name for the ceiling of one world and reachable area: equal inputs give an equal ceiling."""
    digest = hashlib.sha256()
    digest.update(f"v{CEILING_VERSION} {world.shape} {world.resolution_m!r} {spacing_m!r} {beam_count} "
                  f"{range_max_m!r}".encode())
    digest.update(np.packbits(world.solid).tobytes())
    digest.update(np.packbits(reach.centres).tobytes())
    return f"{world.name}-{digest.hexdigest()[:20]}"
