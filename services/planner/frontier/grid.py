"""The frontier baseline's own map: a lidar log-odds grid from raw odometry, and the grid algorithms on it.

Pure apart from ``OccupancyGrid``, mutable state the strategy owns (no bus, clock or logging).
Frontier clusters, the coarse planning grid with inflated obstacles and its Dijkstra path costs:
see the package docstring for the rules.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from schemas.base import Pose2D
from schemas.sweep import sweep_cells
from services.planner.config import FrontierConfig
from services.planner.errors import NoPathFound

HOLE_CLOSING = 2
"""Iterations of the 3 x 3 closing that fills beam gaps in the free space (``significant_unknown``)."""


HOLE_MAX_M2 = 0.05
"""Enclosed unknown pockets smaller than this (m²) are gaps between beams, not unexplored space."""


class OccupancyGrid:
    """A log-odds grid (odom frame), first a square of ``extent_m`` centred on ``(centre_x_m, centre_y_m)``.

    It grows, as a SLAM map does, whenever a scan could reach beyond it: by at least ``grow_m`` on
    each side that needs it, so a building of any size fits and a growth is rare.

    Attributes:
        log_odds: Shape ``(cells, cells)``, float32, row = y, column = x.
        origin_x_m: x of the lower-left corner of cell ``[0, 0]``.
        origin_y_m: y of that corner.
        resolution_m: Cell side.
        scans: Number of scans integrated.
    """

    def __init__(self, centre_x_m: float, centre_y_m: float, config: FrontierConfig) -> None:
        self.config = config
        self.resolution_m = config.resolution_m
        cells = int(math.ceil(config.extent_m / config.resolution_m))
        self.log_odds = np.zeros((cells, cells), dtype=np.float32)
        self.origin_x_m = centre_x_m - cells * config.resolution_m / 2
        self.origin_y_m = centre_y_m - cells * config.resolution_m / 2
        self.scans = 0
        self._lo = np.array([cells, cells])
        self._hi = np.array([-1, -1])

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, columns)``."""
        return self.log_odds.shape  # type: ignore[return-value]

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """``(row, column)`` of a point (may lie outside the grid)."""
        return (int(math.floor((y_m - self.origin_y_m) / self.resolution_m)),
                int(math.floor((x_m - self.origin_x_m) / self.resolution_m)))

    def cover(self, x0_m: float, y0_m: float, x1_m: float, y1_m: float) -> bool:
        """Grow the grid (keeping every cell) so that it holds the box ``[x0, x1] x [y0, y1]``.

        Returns:
            Whether it grew.
        """
        res = self.resolution_m
        rows, cols = self.shape
        grow = max(1, int(math.ceil(self.config.grow_m / res)))
        below = max(0, int(math.ceil((self.origin_y_m - y0_m) / res)))
        left = max(0, int(math.ceil((self.origin_x_m - x0_m) / res)))
        above = max(0, int(math.ceil((y1_m - self.origin_y_m) / res)) - rows)
        right = max(0, int(math.ceil((x1_m - self.origin_x_m) / res)) - cols)
        if not (below or left or above or right):
            return False
        below, left, above, right = (max(n, grow) if n else 0 for n in (below, left, above, right))
        self.log_odds = np.pad(self.log_odds, ((below, above), (left, right)))
        self.origin_x_m -= left * res
        self.origin_y_m -= below * res
        if self._hi[0] < 0:  # nothing touched yet
            self._lo = np.array(self.shape)
        else:
            self._lo = self._lo + [below, left]
            self._hi = self._hi + [below, left]
        return True

    def integrate(self, ranges_m: np.ndarray, angles_rad: np.ndarray, pose: Pose2D, *, range_min_m: float,
                  range_max_m: float) -> None:
        """Ray-trace one scan taken at ``pose`` (odom frame).

        Args:
            ranges_m: Shape ``(beams,)``; 0 or below ``range_min_m`` is a dropped beam.
            angles_rad: Shape ``(beams,)``, robot frame.
            pose: Robot pose in the odom frame.
            range_min_m: Sensor minimum range.
            range_max_m: Sensor maximum range (a beam reading it had no return).
        """
        cfg = self.config
        res = self.resolution_m
        r = np.asarray(ranges_m, dtype=np.float64)
        ok = np.isfinite(r) & (r >= range_min_m) & (r > 0)
        r, a = r[ok], np.asarray(angles_rad, dtype=np.float64)[ok] + pose.yaw_rad
        limit = min(range_max_m, cfg.max_range_m)
        reach = limit + res
        self.cover(pose.x_m - reach, pose.y_m - reach, pose.x_m + reach, pose.y_m + reach)
        hit = r < limit - 1e-6
        r = np.minimum(r, limit)
        c, s = np.cos(a), np.sin(a)
        t = np.arange(0.0, limit, res * 0.5)
        free_mask = t[None, :] < (r[:, None] - res * 0.5)
        fx = pose.x_m + c[:, None] * t[None, :]
        fy = pose.y_m + s[:, None] * t[None, :]
        free = self._flat(fx[free_mask], fy[free_mask])
        occ = self._flat(pose.x_m + c[hit] * r[hit], pose.y_m + s[hit] * r[hit])
        free = np.setdiff1d(np.unique(free), occ)
        flat = self.log_odds.reshape(-1)
        flat[free] -= cfg.miss_log_odds
        flat[np.unique(occ)] += cfg.hit_log_odds
        np.clip(flat, -cfg.clamp_log_odds, cfg.clamp_log_odds, out=flat)
        touched = np.concatenate([free, occ, self._fill_sweep(pose, a, np.where(hit, r - res, r))])
        if touched.size:
            rows, cols = np.divmod(touched, self.shape[1])
            self._lo = np.minimum(self._lo, [rows.min(), cols.min()])
            self._hi = np.maximum(self._hi, [rows.max(), cols.max()])
        self.scans += 1

    def _fill_sweep(self, pose: Pose2D, angles_rad: np.ndarray, ranges_m: np.ndarray) -> np.ndarray:
        """Give the unknown cells inside the sweep's polygon one miss each (``schemas.sweep``); their flat indices.

        Beams 1 degree apart leave most cells between two far beams untouched: unknown slivers whose
        edges split a frontier toward a room seen from afar into pieces below ``min_frontier_size_m``
        (office_60 start 1: the baseline never entered the west room and stopped at 79 %). A robot
        that scans while driving, as explore_lite's does, sees those cells; this one looks once per
        move. The end points of beams with a return are pulled back one cell, so the wall between
        two of them stays as the beams left it. Only unknown cells (log-odds 0) change.
        """
        drawn = sweep_cells(self.shape, origin_x_m=self.origin_x_m, origin_y_m=self.origin_y_m,
                            cell_m=self.resolution_m, x_m=pose.x_m, y_m=pose.y_m, angles_rad=angles_rad,
                            ranges_m=ranges_m)
        if drawn is None:
            return np.zeros(0, dtype=np.int64)
        r0, c0, inside = drawn
        window = self.log_odds[r0:r0 + inside.shape[0], c0:c0 + inside.shape[1]]
        new = inside & (window == 0)
        window[new] = -self.config.miss_log_odds
        rows, cols = np.nonzero(new)
        return (rows + r0) * self.shape[1] + (cols + c0)

    def _flat(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        rows = np.floor((y - self.origin_y_m) / self.resolution_m).astype(np.int64)
        cols = np.floor((x - self.origin_x_m) / self.resolution_m).astype(np.int64)
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        return rows[inside] * self.shape[1] + cols[inside]

    def window(self, margin: int = 3) -> tuple[slice, slice]:
        """Row and column slices around every cell touched so far (plus ``margin``)."""
        if self._hi[0] < 0:
            return slice(0, 0), slice(0, 0)
        r0, c0 = np.maximum(self._lo - margin, 0)
        r1, c1 = np.minimum(self._hi + margin + 1, self.shape)
        return slice(int(r0), int(r1)), slice(int(c0), int(c1))

    def mark(self, log_odds: np.ndarray, *, row0: int = 0, col0: int = 0) -> None:
        """Overwrite a block of cells (tests and tools); extends the touched window."""
        h, w = log_odds.shape
        self.log_odds[row0:row0 + h, col0:col0 + w] = log_odds
        self._lo = np.minimum(self._lo, [row0, col0])
        self._hi = np.maximum(self._hi, [row0 + h - 1, col0 + w - 1])


def classify(log_odds: np.ndarray, config: FrontierConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(free, occupied)`` boolean masks, same shape; the rest is unknown."""
    return log_odds < config.free_log_odds, log_odds > config.occupied_log_odds


def coarsen(free: np.ndarray, occupied: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """``(free, occupied)`` of the planning grid: blocks of ``factor`` x ``factor`` mapping cells.

    A block is occupied if any of its cells is, free if any is free and none is occupied (the window
    is padded with unknown cells to a multiple of ``factor``).
    """
    if factor == 1:
        return free & ~occupied, occupied.copy()
    rows, cols = free.shape
    pr, pc = -rows % factor, -cols % factor
    f = np.pad(free, ((0, pr), (0, pc)))
    o = np.pad(occupied, ((0, pr), (0, pc)))
    anyf = np.zeros(((rows + pr) // factor, (cols + pc) // factor), dtype=bool)
    occ = np.zeros_like(anyf)
    for dr in range(factor):  # strided ORs: several times faster than any() over block axes
        for dc in range(factor):
            anyf |= f[dr::factor, dc::factor]
            occ |= o[dr::factor, dc::factor]
    return anyf & ~occ, occ


def clearance_map(occupied: np.ndarray, resolution_m: float) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest occupied centre (inf without obstacles)."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    return np.asarray(ndimage.distance_transform_edt(~occupied), dtype=np.float64) * resolution_m


def block_clearance(occupied: np.ndarray, resolution_m: float, factor: int) -> np.ndarray:
    """Clearance (m) of each planning block: the mean of its mapping cells' ``clearance_map``.

    The mean of the distances at the block's cells is about the distance at its centre; padding
    cells (a window not a multiple of ``factor``) count as far from obstacles.
    """
    fine = clearance_map(occupied, resolution_m)
    if factor == 1:
        return fine
    rows, cols = fine.shape
    pr, pc = -rows % factor, -cols % factor
    padded = np.pad(fine, ((0, pr), (0, pc)), constant_values=np.inf)
    padded = np.where(np.isinf(padded), 1e6, padded)
    total = np.zeros(((rows + pr) // factor, (cols + pc) // factor))
    for dr in range(factor):
        for dc in range(factor):
            total += padded[dr::factor, dc::factor]
    out = total / (factor * factor)
    return np.where(out >= 1e5, np.inf, out)


def passable_mask(free: np.ndarray, occupied: np.ndarray, resolution_m: float, robot_radius_m: float,
                  clearance: np.ndarray | None = None) -> np.ndarray:
    """Free cells whose centre is at least ``robot_radius_m + resolution_m / 2`` from every occupied centre.

    The half cell covers an obstacle anywhere inside an occupied cell of ``resolution_m``.
    """
    if robot_radius_m <= 0 or not occupied.any():
        return free & ~occupied
    if clearance is None:
        clearance = clearance_map(occupied, resolution_m)
    return free & (clearance >= robot_radius_m + resolution_m / 2)


def clearance_penalty(clearance: np.ndarray, config: FrontierConfig, resolution_m: float) -> np.ndarray:
    """Extra cost per metre travelled through a cell closer to obstacles than ``clearance_m``.

    Like a costmap's inflation decay: 0 at ``clearance_m``, ``clearance_weight`` at the inscribed
    radius. It keeps paths off walls, where the motion service's obstacle repulsion would slow or stall.
    """
    hard = config.body.radius_m + resolution_m / 2
    soft = max(config.clearance_m, hard + 1e-6)
    return config.clearance_weight * np.clip((soft - clearance) / (soft - hard), 0.0, 1.0)


def path_costs(passable: np.ndarray, start: tuple[int, int], resolution_m: float,
               penalty: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cheapest 8-connected path cost from ``start`` to every cell, one Dijkstra.

    A step costs its length (m) times ``1 + `` the mean ``penalty`` of its two cells, so without a
    penalty the cost is the path length. Diagonal steps may not cut a corner (both orthogonal
    neighbours must be passable). The start cell is always allowed.

    Args:
        passable: Shape ``(rows, cols)`` boolean.
        start: ``(row, column)``.
        resolution_m: Cell side.
        penalty: Optional extra cost per metre in each cell, same shape.

    Returns:
        ``(distance, predecessor)``: cost in metres (inf where unreachable), shape ``(rows, cols)``;
        predecessor the flat index of the previous cell on the path (-1 at the start and unreachable).
    """
    rows, cols = passable.shape
    dist = np.full((rows, cols), np.inf)
    pred = np.full((rows, cols), -1, dtype=np.int64)
    if not (0 <= start[0] < rows and 0 <= start[1] < cols):
        return dist, pred
    ok = passable.copy()
    ok[start] = True
    flat = np.flatnonzero(ok)
    node = np.full(rows * cols, -1, dtype=np.int64)
    node[flat] = np.arange(flat.size)
    node = node.reshape(rows, cols)
    src: list[np.ndarray] = []
    dst: list[np.ndarray] = []
    wts: list[np.ndarray] = []
    diag = math.sqrt(2) * resolution_m
    for dr, dc, w in ((0, 1, resolution_m), (1, 0, resolution_m), (1, 1, diag), (1, -1, diag)):
        a = ok[:rows - dr, max(0, -dc):cols - max(0, dc)]
        b = ok[dr:rows, max(0, dc):cols + min(0, dc)]
        m = a & b
        if dr and dc:
            m &= ok[dr:rows, max(0, -dc):cols - max(0, dc)] & ok[:rows - dr, max(0, dc):cols + min(0, dc)]
        na = node[:rows - dr, max(0, -dc):cols - max(0, dc)][m]
        nb = node[dr:rows, max(0, dc):cols + min(0, dc)][m]
        src += [na, nb]
        dst += [nb, na]
        if penalty is None:
            wts.append(np.full(2 * na.size, w))
        else:
            pa = penalty[:rows - dr, max(0, -dc):cols - max(0, dc)][m]
            pb = penalty[dr:rows, max(0, dc):cols + min(0, dc)][m]
            step = w * (1.0 + 0.5 * (pa + pb))
            wts += [step, step]
    n = flat.size
    matrix = csr_matrix((np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))), shape=(n, n))
    d, p = dijkstra(matrix, directed=True, indices=int(node[start]), return_predecessors=True)
    dist.reshape(-1)[flat] = d
    pred.reshape(-1)[flat] = np.where(p >= 0, flat[np.maximum(p, 0)], -1)
    return dist, pred


def extract_path(pred: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells from ``start`` to ``goal`` along ``path_costs``' predecessors (computed from ``start``).

    Raises:
        NoPathFound: ``goal`` was not reached.
    """
    rows, cols = pred.shape
    if not (0 <= goal[0] < rows and 0 <= goal[1] < cols):
        raise NoPathFound(f"goal cell {goal} is outside the grid")
    if goal != start and pred[goal] < 0:
        raise NoPathFound(f"no path from {start} to {goal}")
    flat = pred.reshape(-1)
    k = goal[0] * cols + goal[1]
    path = [k]
    while flat[k] >= 0:
        k = int(flat[k])
        path.append(k)
        if len(path) > rows * cols:
            raise NoPathFound("predecessor cycle")  # cannot happen with a Dijkstra tree
    return [divmod(k, cols) for k in reversed(path)]


def significant_unknown(free: np.ndarray, occupied: np.ndarray, config: FrontierConfig) -> np.ndarray:
    """Unknown cells that stand for unexplored space, not for gaps in the ray-traced free space.

    Beams diverge (360 beams are 0.21 m apart at 12 m), leaving unknown slivers and specks inside
    seen space. A morphological closing of the free mask (gaps up to ``2 * HOLE_CLOSING`` cells)
    and dropping enclosed unknown pockets smaller than ``HOLE_MAX_M2`` removes them.
    """
    # HOLE_CLOSING closings by a 3 x 3 square are one by a (2k+1) square; outside the window is not free
    side = 2 * HOLE_CLOSING + 1
    kernel = np.ones((side, side), np.uint8)
    closed = cv2.morphologyEx(free.astype(np.uint8), cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_CONSTANT,
                              borderValue=0) > 0
    unknown = ~(free | closed) & ~occupied
    count, found = cv2.connectedComponents(unknown.astype(np.uint8), connectivity=4)
    if count <= 1:
        return unknown
    labels = np.asarray(found, dtype=np.int64)
    sizes = np.bincount(labels.reshape(-1), minlength=count)
    small = sizes * config.resolution_m ** 2 < HOLE_MAX_M2
    small[0] = False
    # a pocket touching the window's border is open to the unexplored rest of the grid
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    small[border] = False
    return unknown & ~small[labels]


def frontier_clusters(free: np.ndarray, occupied: np.ndarray,
                      config: FrontierConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """Frontier clusters ``(rows, cols)`` of at least ``min_frontier_size_m``.

    Frontier cells are free cells with a (significant) unknown 4-neighbour, grouped by 8-connectivity.
    """
    unknown = significant_unknown(free, occupied, config)
    near_unknown = np.zeros_like(unknown)
    near_unknown[1:, :] |= unknown[:-1, :]
    near_unknown[:-1, :] |= unknown[1:, :]
    near_unknown[:, 1:] |= unknown[:, :-1]
    near_unknown[:, :-1] |= unknown[:, 1:]
    cells = free & near_unknown
    count, found = cv2.connectedComponents(cells.astype(np.uint8), connectivity=8)
    if count <= 1:
        return []
    labels = np.asarray(found, dtype=np.int64)
    min_cells = config.min_frontier_size_m / config.resolution_m
    sizes = np.bincount(labels.reshape(-1), minlength=count)
    keep = np.flatnonzero(sizes >= max(min_cells, 1))
    keep = keep[keep > 0]
    if keep.size == 0:
        return []
    wanted = np.zeros(count, dtype=bool)
    wanted[keep] = True
    rr, cc = np.nonzero(wanted[labels])
    lab = labels[rr, cc]
    order = np.argsort(lab, kind="stable")
    rr, cc, lab = rr[order], cc[order], lab[order]
    splits = np.flatnonzero(np.diff(lab)) + 1
    return list(zip(np.split(rr, splits), np.split(cc, splits), strict=True))


def _escape(passable: np.ndarray, occupied: np.ndarray, robot: tuple[int, int], radius_cells: int) -> np.ndarray:
    """Let the robot leave an inflated zone it stands in: non-occupied cells near it become passable."""
    rows, cols = passable.shape
    r, c = robot
    if not (0 <= r < rows and 0 <= c < cols) or passable[r, c]:
        return passable
    out = passable.copy()
    r0, r1 = max(0, r - radius_cells), min(rows, r + radius_cells + 1)
    c0, c1 = max(0, c - radius_cells), min(cols, c + radius_cells + 1)
    out[r0:r1, c0:c1] |= ~occupied[r0:r1, c0:c1]
    return out
