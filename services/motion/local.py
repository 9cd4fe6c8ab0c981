"""Which way round an obstacle leads to the goal, from one lidar sweep (robot frame).

Pure: numpy and scipy. When the potential field cannot go on and the escape begins, it must pick a
side to slide along. The lidar-gap rule alone takes the open heading nearest to the goal bearing,
which is often the wrong side: a short hop round the end of a wall has its nearest opening away
from the wall's end, and the escape then slides 4-5 m up a corridor until the stall timer ends the
move (issue 12, house_150). ``side_by_map`` looks at the sweep as a small map instead: cells a beam
crossed are free, its end point is an obstacle, the rest is unknown; obstacles grow by the robot's
clearance, and the cheapest path from the robot to the goal (unknown cells cost more than seen free
ones, so the path keeps to what the lidar saw) says on which side of the goal bearing the way round
begins.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from schemas.geometry import wrap_angle
from schemas.simulator import LaserScan

FloatArray = npt.NDArray[np.float64]

CELL_M = 0.1
"""Side of a cell of the sweep's map, m."""
UNKNOWN_COST = 2.0
"""Cost of crossing a cell no beam crossed, per metre, against 1 for a cell a beam crossed."""
LOOK_M = 1.0
"""The path's direction is read at the first of its points this far from the robot, m."""
SAME_SIDE_RAD = math.radians(10)
"""A path leaving within this angle of the goal bearing prefers no side."""
MARGIN_M = 1.5
"""The map reaches this far beyond the goal (and at least 3 m from the robot), m."""
MAX_HALF_M = 8.0
"""The map's half side at most, m (a farther goal is put on its edge, along its bearing)."""


def side_by_map(scan: LaserScan, goal_xy: tuple[float, float], *, clearance_m: float) -> int:
    """The side (+1 left of the goal bearing, -1 right, 0 no preference) the way to the goal begins on.

    Args:
        scan: One sweep (robot frame).
        goal_xy: The waypoint in the robot frame, m.
        clearance_m: How far the robot's centre must stay from an end point, m.

    Returns:
        +1 or -1 when the cheapest path through the sweep's map leaves more than ``SAME_SIDE_RAD`` to
        that side of the goal bearing, else 0 (no path, or the path heads for the goal).

    Examples:
        >>> import struct
        >>> angles = -math.pi + (2 * math.pi / 360) * np.arange(360)
        >>> # a wall 1 m ahead from y = -4 m to y = +0.5 m: the way round is on the left
        >>> r = [1.0 / math.cos(a) if abs(a) < 1.5 and -4.0 <= math.tan(a) <= 0.5 else 12.0 for a in angles]
        >>> scan = LaserScan(tick=0, angle_min_rad=-math.pi, angle_increment_rad=2 * math.pi / 360,
        ...                  range_min_m=0.1, range_max_m=12.0, beam_count=360, ranges_m=struct.pack("<360f", *r))
        >>> side_by_map(scan, (3.0, 0.0), clearance_m=0.27)
        1
    """
    gx, gy = goal_xy
    bearing = math.atan2(gy, gx)
    dist = math.hypot(gx, gy)
    half = min(MAX_HALF_M, max(3.0, dist + MARGIN_M))
    if dist > half - CELL_M:
        gx, gy = (half - CELL_M) * math.cos(bearing), (half - CELL_M) * math.sin(bearing)
    n = int(math.ceil(2 * half / CELL_M))
    occupied, free = _sweep_map(scan, half, n)
    clear = np.asarray(ndimage.distance_transform_edt(~occupied), dtype=np.float64) * CELL_M
    passable = clear > clearance_m
    centre = _cell(0.0, 0.0, half, n)
    cy, cx = np.ogrid[:n, :n]
    near_robot = (cy - centre[0]) ** 2 + (cx - centre[1]) ** 2 <= (0.8 * clearance_m / CELL_M) ** 2
    passable |= near_robot & ~occupied  # the robot may stand closer to a wall than it may drive to one
    goal = _cell(gx, gy, half, n)
    if not passable[goal]:
        return 0
    cost = np.where(free, 1.0, UNKNOWN_COST)
    graph = _grid_graph(passable, cost)
    start = centre[0] * n + centre[1]
    _, pred = dijkstra(graph, directed=False, indices=start, return_predecessors=True)
    node = goal[0] * n + goal[1]
    if node != start and pred[node] < 0:
        return 0
    path: list[int] = []
    while node >= 0:
        path.append(int(node))
        node = int(pred[node])
    path.reverse()
    rows, cols = np.divmod(np.array(path), n)
    px = (cols - centre[1]) * CELL_M
    py = (rows - centre[0]) * CELL_M
    far = np.flatnonzero(np.hypot(px, py) >= min(LOOK_M, 0.9 * dist))
    if len(far) == 0:
        return 0
    k = int(far[0])
    offset = wrap_angle(math.atan2(float(py[k]), float(px[k])) - bearing)
    if abs(offset) <= SAME_SIDE_RAD:
        return 0
    return 1 if offset > 0 else -1


def _cell(x_m: float, y_m: float, half_m: float, n: int) -> tuple[int, int]:
    """The (row, column) of a robot-frame point; row grows with y, column with x."""
    col = min(n - 1, max(0, int((x_m + half_m) / CELL_M)))
    row = min(n - 1, max(0, int((y_m + half_m) / CELL_M)))
    return row, col


def _sweep_map(scan: LaserScan, half_m: float, n: int) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """End points (occupied) and the cells beams crossed (free) of a sweep, on an n x n grid."""
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)
    angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(scan.beam_count, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= scan.range_min_m)
        hit = valid & (ranges < scan.range_max_m * (1 - 1e-6))
    reach = np.where(valid, np.minimum(ranges, scan.range_max_m), 0.0)
    occupied = np.zeros((n, n), dtype=bool)
    hx = ranges[hit] * np.cos(angles[hit])
    hy = ranges[hit] * np.sin(angles[hit])
    inside = (np.abs(hx) < half_m) & (np.abs(hy) < half_m)
    occupied[((hy[inside] + half_m) / CELL_M).astype(int), ((hx[inside] + half_m) / CELL_M).astype(int)] = True
    steps = np.arange(0.0, half_m * math.sqrt(2.0), CELL_M / 2)
    along = steps[None, :] < (reach[:, None] - CELL_M)
    sx = (steps[None, :] * np.cos(angles)[:, None])[along]
    sy = (steps[None, :] * np.sin(angles)[:, None])[along]
    inside = (np.abs(sx) < half_m) & (np.abs(sy) < half_m)
    free = np.zeros((n, n), dtype=bool)
    free[((sy[inside] + half_m) / CELL_M).astype(int), ((sx[inside] + half_m) / CELL_M).astype(int)] = True
    free &= ~occupied
    return occupied, free


def _grid_graph(passable: npt.NDArray[np.bool_], cost: FloatArray) -> coo_matrix:
    """The 8-connected graph of passable cells, an edge costing its length times its cells' mean cost."""
    n_rows, n_cols = passable.shape
    index = np.arange(n_rows * n_cols).reshape(n_rows, n_cols)
    src: list[npt.NDArray[np.int64]] = []
    dst: list[npt.NDArray[np.int64]] = []
    weight: list[FloatArray] = []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = (slice(0, n_rows - dr), slice(max(0, -dc), n_cols - max(0, dc)))
        b = (slice(dr, n_rows), slice(max(0, dc), n_cols - max(0, -dc)))
        both = passable[a] & passable[b]
        src.append(index[a][both])
        dst.append(index[b][both])
        weight.append(math.hypot(dr, dc) * CELL_M * 0.5 * (cost[a][both] + cost[b][both]))
    size = n_rows * n_cols
    return coo_matrix((np.concatenate(weight), (np.concatenate(src), np.concatenate(dst))), shape=(size, size))
