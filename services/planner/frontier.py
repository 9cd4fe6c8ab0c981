"""Frontier-exploration baseline: lidar occupancy grid, frontier clusters, shortest paths, blacklisting.

Pure apart from ``OccupancyGrid`` and ``FrontierState``, the mutable state the adapter owns and
updates from ``LaserScan`` + ``Odometry`` and ``MoveResult`` (no bus, clock or logging here).

- Grid: log-odds per cell (default 0.05 m), built with *raw wheel odometry*, drift included, as a
  lidar-only baseline without SLAM would be. Beams are ray-traced (cells crossed: miss, end cell:
  hit); a beam reading ``range_max`` or beyond ``max_range_m`` marks only free space.
- Frontiers: free cells with an unknown 4-neighbour, grouped by 8-connectivity; clusters smaller
  than ``min_frontier_size_m`` are ignored, and so are gaps between diverging beams
  (``significant_unknown``).
- Paths: one Dijkstra per decision (``scipy.sparse.csgraph``, 8-connected) from the robot over a
  coarser planning grid (``planning_resolution_m``, blocks of mapping cells), obstacles inflated by
  the robot radius; it gives the path length to every frontier cell at once. A frontier is approached
  from reachable cells within ``approach_m`` of it; one with none is ignored (it may become
  reachable later).
- Cost as in explore_lite: ``distance_weight * distance_m - size_weight * size_m`` (path cost
  from the robot to the nearest reachable cell of the frontier, metres weighted up within
  ``clearance_m`` of obstacles as a costmap's inflation does; size = cells x resolution);
  cheapest first. Target: the reachable cell nearest the frontier's centroid.
- Frame: waypoints are in the odom frame and ``MoveTo.believed_start`` is the odometry pose at the
  decision, so motion's believed-to-odom rotation is the identity and the move is pure odometry.
  (At the first observation the believed frame equals the odom frame.)
- Failure: a frontier whose move ends in anything but REACHED, that was pursued ``MAX_ATTEMPTS``
  decisions without getting closer, or that is still a frontier once the robot stands on its
  target is blacklisted (targets within ``blacklist_radius_m`` are skipped from then on).
- Stop rule: done when no reachable, non-blacklisted frontier of ``min_frontier_size_m`` is left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from schemas.base import Point2D, Pose2D
from schemas.geometry import sector_toward
from schemas.planner import CandidateTerms, PlannerMode
from services.planner.config import FrontierConfig, PlannerConfig
from services.planner.errors import NoPathFound
from services.planner.plan import Plan, PlanContext

MAX_ATTEMPTS = 8
"""Consecutive decisions on one frontier without progress before it is blacklisted (a timeout)."""

HOLE_CLOSING = 2
"""Iterations of the 3 x 3 closing that fills beam gaps in the free space (``significant_unknown``)."""

HOLE_MAX_M2 = 0.05
"""Enclosed unknown pockets smaller than this (m²) are gaps between beams, not unexplored space."""

PROGRESS_M = 0.1
"""A decision makes progress when the path to the target is this much shorter than ever before."""


class OccupancyGrid:
    """A square log-odds grid centred on ``(centre_x_m, centre_y_m)`` (odom frame).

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

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        """``(x_m, y_m)`` of a cell centre."""
        return (self.origin_x_m + (col + 0.5) * self.resolution_m,
                self.origin_y_m + (row + 0.5) * self.resolution_m)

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
        touched = np.concatenate([free, occ])
        if touched.size:
            rows, cols = np.divmod(touched, self.shape[1])
            self._lo = np.minimum(self._lo, [rows.min(), cols.min()])
            self._hi = np.maximum(self._hi, [rows.max(), cols.max()])
        self.scans += 1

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


@dataclass(frozen=True, slots=True)
class Frontier:
    """One frontier cluster.

    Attributes:
        size_m: Cells x resolution.
        distance_m: Path cost from the robot to its nearest reachable cell (m, clearance-weighted).
        target: ``(row, column)``, in the decision's planning grid (``Search``), of the reachable cell
            nearest its centroid.
        target_xy_m: That planning cell's centre, odom frame.
        cost: explore_lite cost (lower is better).
    """

    size_m: float
    distance_m: float
    target: tuple[int, int]
    target_xy_m: tuple[float, float]
    cost: float


@dataclass
class FrontierState:
    """What the frontier strategy remembers (owned by the adapter).

    Attributes:
        grid: The occupancy grid, None before the first scan.
        pose: Latest odometry pose.
        blacklist: Failed frontier targets, odom frame.
        goal_id: ``MoveTo.goal_id`` of the pending frontier move, -1 if none.
        target_xy_m: Frontier target of that move.
        attempts: Consecutive decisions on that target without progress.
        best_distance_m: Lowest path cost to that target seen so far.
    """

    grid: OccupancyGrid | None = None
    pose: Pose2D | None = None
    blacklist: list[tuple[float, float]] = field(default_factory=list)
    goal_id: int = -1
    target_xy_m: tuple[float, float] | None = None
    attempts: int = 0
    best_distance_m: float = math.inf

    def fail(self) -> None:
        """Blacklist the current target (its move failed or timed out)."""
        if self.target_xy_m is not None:
            self.blacklist.append(self.target_xy_m)
        self.target_xy_m = None
        self.attempts = 0
        self.best_distance_m = math.inf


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
    f = np.pad(free, ((0, pr), (0, pc))).reshape((rows + pr) // factor, factor, (cols + pc) // factor, factor)
    o = np.pad(occupied, ((0, pr), (0, pc))).reshape(f.shape)
    occ = o.any(axis=(1, 3))
    return f.any(axis=(1, 3)) & ~occ, occ


def clearance_map(occupied: np.ndarray, resolution_m: float) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest occupied centre (inf without obstacles)."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    return ndimage.distance_transform_edt(~occupied) * resolution_m


def passable_mask(free: np.ndarray, occupied: np.ndarray, resolution_m: float, robot_radius_m: float,
                  clearance: np.ndarray | None = None) -> np.ndarray:
    """Free cells whose centre is at least ``robot_radius_m + resolution_m / 2`` from every occupied centre.

    The half cell covers an obstacle anywhere inside a coarse occupied block.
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
    closed = ndimage.binary_closing(free, structure=np.ones((3, 3), dtype=bool), iterations=HOLE_CLOSING,
                                    border_value=0)
    unknown = ~(free | closed) & ~occupied
    labels, count = ndimage.label(unknown)
    if count == 0:
        return unknown
    sizes = np.bincount(labels.reshape(-1), minlength=count + 1)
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
    labels, count = ndimage.label(cells, structure=np.ones((3, 3), dtype=bool))
    if count == 0:
        return []
    min_cells = config.min_frontier_size_m / config.resolution_m
    sizes = np.bincount(labels.reshape(-1), minlength=count + 1)
    keep = np.flatnonzero(sizes >= max(min_cells, 1))
    keep = keep[keep > 0]
    if keep.size == 0:
        return []
    rr, cc = np.nonzero(np.isin(labels, keep))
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


@dataclass
class Search:
    """The planning-grid arrays of one decision.

    Attributes:
        passable: Coarse passable mask (inflated, robot escape applied).
        distance: Path cost (m, clearance-weighted) from the robot to each coarse cell.
        predecessor: Dijkstra predecessors (flat coarse indices).
        origin: Fine ``(row, column)`` of the window's corner (coarse cell ``[0, 0]`` starts there).
        factor: Fine cells per coarse cell side.
        robot: Robot's coarse cell.
    """

    passable: np.ndarray
    distance: np.ndarray
    predecessor: np.ndarray
    origin: tuple[int, int]
    factor: int
    robot: tuple[int, int]


def rank_frontiers(state: FrontierState, config: FrontierConfig) -> tuple[list[Frontier], Search]:
    """Reachable frontiers of the grid, cheapest first, blacklisted ones removed; plus the search.

    Frontiers are found on the mapping grid; reachability and distance come from one Dijkstra on the
    coarser planning grid (``planning_resolution_m``, obstacles inflated by the robot radius). A
    frontier's cells are approached from the nearest reachable planning cell within ``approach_m``
    (none: the frontier is ignored). Its distance is the path cost to its nearest cell (explore_lite's
    ``min_distance``, along the path, weighted near obstacles), its target the approach cell of the
    cell nearest its centroid.
    """
    grid, pose = state.grid, state.pose
    assert grid is not None and pose is not None
    res = config.resolution_m
    factor = max(1, int(round(config.planning_resolution_m / res)))
    pres = factor * res
    rs, cs = grid.window(margin=max(3, int(math.ceil(config.body.radius_m / res)) + 2))
    robot_f = grid.cell_of(pose.x_m, pose.y_m)
    # keep the robot inside the window (it may stand on cells no scan touched)
    rows, cols = grid.shape
    rr_, rc_ = min(max(robot_f[0], 0), rows - 1), min(max(robot_f[1], 0), cols - 1)
    r0, c0 = min(rs.start, max(0, rr_ - factor)), min(cs.start, max(0, rc_ - factor))
    r1, c1 = max(rs.stop, min(rows, rr_ + factor + 1)), max(cs.stop, min(cols, rc_ + factor + 1))
    lo = grid.log_odds[r0:r1, c0:c1]
    free, occupied = classify(lo, config)
    cfree, cocc = coarsen(free, occupied, factor)
    robot = ((rr_ - r0) // factor, (rc_ - c0) // factor)
    clearance = clearance_map(cocc, pres)
    passable = passable_mask(cfree, cocc, pres, config.body.radius_m, clearance)
    passable = _escape(passable, cocc, robot, int(math.ceil(config.body.radius_m / pres)) + 1)
    distance, predecessor = path_costs(passable, robot, pres, clearance_penalty(clearance, config, pres))
    search = Search(passable, distance, predecessor, (r0, c0), factor, robot)
    # every planning cell's nearest reachable cell: a frontier is approached from there if it is
    # within approach_m (the lidar sees past it without standing on it)
    reachable = np.isfinite(distance)
    gap, (near_r, near_c) = ndimage.distance_transform_edt(~reachable, return_indices=True)
    gap = gap * pres
    ranked: list[Frontier] = []
    for rr, cc in frontier_clusters(free, occupied, config):
        kr, kc = rr // factor, cc // factor
        ok = gap[kr, kc] <= config.approach_m
        if not ok.any() or not reachable.any():
            continue  # unreachable now (ignored, not blacklisted: it may open up later)
        ar, ac = near_r[kr, kc], near_c[kr, kc]
        d = distance[ar, ac] + gap[kr, kc]
        cy, cx = rr.mean(), cc.mean()
        pr, pc = rr[ok], cc[ok]
        j = int(np.argmin((pr - cy) ** 2 + (pc - cx) ** 2))
        target = (int(ar[ok][j]), int(ac[ok][j]))
        tx = grid.origin_x_m + (c0 + (target[1] + 0.5) * factor) * res
        ty = grid.origin_y_m + (r0 + (target[0] + 0.5) * factor) * res
        if any(math.hypot(tx - bx, ty - by) <= config.blacklist_radius_m for bx, by in state.blacklist):
            continue
        dmin = float(d[ok].min())
        size = rr.size * res
        ranked.append(Frontier(size, dmin, target, (tx, ty),
                               config.distance_weight * dmin - config.size_weight * size))
    ranked.sort(key=lambda f: (f.cost, f.target))
    return ranked, search


def _waypoints(path: list[tuple[int, int]], grid: OccupancyGrid, search: Search,
               config: FrontierConfig) -> list[Point2D]:
    """Waypoints every ``waypoint_spacing_m`` along the path, up to ``max_path_m`` of it."""
    pres = search.factor * config.resolution_m
    cells_a = np.asarray(path, dtype=np.float64)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(cells_a, axis=0).T) * pres)])
    keep = [i for i in range(1, len(path)) if along[i] <= config.max_path_m] or [len(path) - 1]
    out: list[Point2D] = []
    last = 0.0
    for n, i in enumerate(keep):
        if along[i] - last >= config.waypoint_spacing_m - 1e-9 or n == len(keep) - 1:
            r, c = path[i]
            x = grid.origin_x_m + search.origin[1] * config.resolution_m + (c + 0.5) * pres
            y = grid.origin_y_m + search.origin[0] * config.resolution_m + (r + 0.5) * pres
            out.append(Point2D(x_m=x, y_m=y))
            last = along[i]
    return out


def plan_frontier(ctx: PlanContext, config: PlannerConfig) -> Plan:
    """The frontier baseline's decision (a ``core.PlanningStrategy``); mutates only the target memory.

    The cheapest reachable frontier (explore_lite cost) is pursued along its Dijkstra path. It is
    blacklisted when pursued ``MAX_ATTEMPTS`` decisions without getting closer (a progress timeout), or
    when the robot stands on its target and it is still a frontier (nothing more to see from there).
    Done when no reachable, non-blacklisted frontier of at least ``min_frontier_size_m`` is left.

    Args:
        ctx: A ``PlanContext`` whose ``frontier`` is a ``FrontierState``.
        config: Planner configuration (``config.frontier``).

    Returns:
        A plan whose waypoints follow the path (odom frame), or a done plan.
    """
    state = ctx.frontier
    fcfg = config.frontier
    sectors = ctx.graph.action_count - 1
    if not isinstance(state, FrontierState) or state.grid is None or state.pose is None:
        return Plan(PlannerMode.FRONTIER, -1, -1, reason="no scan with odometry yet: waiting")
    pose = state.pose
    ranked, search = rank_frontiers(state, fcfg)
    arrive_m = max(fcfg.blacklist_radius_m, 2 * config.move_tolerance_m)

    def blacklisted(f: Frontier) -> bool:
        return any(math.hypot(f.target_xy_m[0] - bx, f.target_xy_m[1] - by) <= fcfg.blacklist_radius_m
                   for bx, by in state.blacklist)

    chosen: Frontier | None = None
    for f in ranked:
        if blacklisted(f):
            continue
        same = state.target_xy_m is not None and math.hypot(
            f.target_xy_m[0] - state.target_xy_m[0], f.target_xy_m[1] - state.target_xy_m[1]) <= fcfg.blacklist_radius_m
        remaining = float(search.distance[f.target])
        if same:
            progressed = remaining < state.best_distance_m - PROGRESS_M
            attempts = 1 if progressed else state.attempts + 1
            here = math.hypot(f.target_xy_m[0] - pose.x_m, f.target_xy_m[1] - pose.y_m) <= arrive_m
            if here or attempts > MAX_ATTEMPTS:
                state.fail()  # reached and still a frontier, or no progress: give up on it
                continue
            state.attempts = attempts
            state.best_distance_m = min(state.best_distance_m, remaining)
        else:
            state.attempts, state.best_distance_m = 1, remaining
        state.target_xy_m = f.target_xy_m
        chosen = f
        break
    if chosen is None:
        state.target_xy_m = None
        return Plan(PlannerMode.FRONTIER, -1, -1, done=True,
                    reason=f"exploration complete: no reachable frontier of {fcfg.min_frontier_size_m:.2f} m "
                           f"or more left ({len(state.blacklist)} blacklisted)")
    candidates = [CandidateTerms(
        action=sector_toward(f.target_xy_m[0] - pose.x_m, f.target_xy_m[1] - pose.y_m, sectors),
        target_place_id=-1, info_gain=fcfg.size_weight * f.size_m, utility=0.0,
        collision_cost=fcfg.distance_weight * f.distance_m, visits=0, value=-f.cost,
        probability=1.0 if f is chosen else 0.0) for f in ranked if not blacklisted(f)][:config.max_candidates]
    path = extract_path(search.predecessor, search.robot, chosen.target)
    return Plan(PlannerMode.FRONTIER, -1, -1, candidates, _waypoints(path, state.grid, search, fcfg),
                start=pose, reason=f"frontier of {chosen.size_m:.2f} m at {chosen.distance_m:.2f} m "
                                   f"(cost {chosen.cost:.2f}), path {len(path)} cells",
                timeout_s=fcfg.move_timeout_s)
