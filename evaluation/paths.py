"""Evaluation on the true map: shortest paths for goal-reaching ratios (the evaluator's, not the agent's).

Pure functions of a free-space grid: no zenoh, no files.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from schemas.robot import RobotBody
from worlds.maps import World

BoolArray = npt.NDArray[np.bool_]


def inflate(free: BoolArray, *, radius_cells: float) -> BoolArray:
    """Cells whose centre is at least ``radius_cells`` from every solid cell."""
    dist = np.asarray(ndimage.distance_transform_edt(free))
    return dist > radius_cells


def grid_distances(free: BoolArray, source: tuple[int, int], *, resolution_m: float) -> npt.NDArray[np.float64]:
    """Shortest 8-connected path length (m) from ``source`` to every cell of ``free`` (inf if unreachable).

    Args:
        free: Traversable cells, shape (rows, cols).
        source: ``(row, col)`` start cell; if it is not free, the nearest free cell is used.
        resolution_m: Cell size.
    """
    rows, cols = free.shape
    if not free[source]:
        idx = np.argwhere(free)
        if len(idx) == 0:
            return np.full(free.shape, np.inf)
        source = tuple(idx[np.argmin(np.hypot(idx[:, 0] - source[0], idx[:, 1] - source[1]))])
    ids = np.arange(rows * cols).reshape(rows, cols)
    src, dst, weight = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        if dr and dc:
            a &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        src.append(ids[r0:r1, c0:c1][a])
        dst.append(ids[r0 + dr:r1 + dr, c0 + dc:c1 + dc][a])
        weight.append(np.full(int(a.sum()), math.hypot(dr, dc) * resolution_m))
    s, d, w = np.concatenate(src), np.concatenate(dst), np.concatenate(weight)
    graph = coo_matrix((w, (s, d)), shape=(rows * cols, rows * cols)).tocsr()
    dist = dijkstra(graph, directed=False, indices=int(ids[source]))
    return dist.reshape(rows, cols)


def shortest_path_m(world: World, start_xy: tuple[float, float], goal_xy: tuple[float, float], *,
                    robot_radius_m: float = RobotBody().radius_m) -> float:
    """Length of the shortest collision-free path between two world points (inf if none)."""
    res = world.resolution_m
    free = inflate(world.free, radius_cells=robot_radius_m / res)
    dist = grid_distances(free, world.cell_of(*start_xy), resolution_m=res)
    r, c = world.cell_of(*goal_xy)
    if not (0 <= r < free.shape[0] and 0 <= c < free.shape[1]):
        return math.inf
    if not free[r, c]:
        window = dist[max(0, r - 4):r + 5, max(0, c - 4):c + 5]
        return float(window.min()) if window.size else math.inf
    return float(dist[r, c])
