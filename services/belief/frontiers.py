"""Frontiers: where seen free space meets unseen space, made into places the planner can reach.

Pure: no I/O. ``frontier_regions`` finds the reachable frontier clusters of the visibility grid,
``geodesic.geodesic_paths`` the grid paths to them, and ``link_frontiers`` chains them into the place graph
(a frontier is where the novelty behind it lives).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from schemas.geometry import reverse_action, sector_of
from services.belief import cellgraph
from services.belief.config import BeliefConfig
from services.belief.geodesic import geodesic_paths
from services.belief.graph import BLOCKED, BoolArray, FloatArray, IntArray, MapEditor
from services.belief.passage import Passage, passage
from services.belief.tiles import FrontierTiles, TiledReach, reachable_clusters
from services.belief.visibility import VisibilityGrid, opaque_cells


@dataclass(frozen=True, slots=True)
class Frontiers:
    """Frontier regions of the grid reachable by the robot (``frontier_regions``).

    Attributes:
        points: Shape (K, 2), believed frame, metres: one point per frontier cluster (its cell
            nearest the cluster's centroid), largest cluster first.
        sizes: Shape (K,), cells per cluster.
        reachable: Shape (rows, cols) of the window, True for the seen-free cells at least the
            clearance from seen-occupied ones that the robot can reach through such cells (an
            array, or ``tiles.TiledReach``: indexed alike, made from the grid's tiles when asked for).
        row0: Grid row of the window's first row.
        col0: Grid column of the window's first column.
    """

    points: FloatArray
    sizes: npt.NDArray[np.int64]
    reachable: BoolArray | TiledReach
    row0: int
    col0: int

    def reaches(self, grid: VisibilityGrid, x_m: float, y_m: float) -> bool:
        """Whether the cell of the point ``(x_m, y_m)`` is in ``reachable`` (False off the grid or the window)."""
        row = math.floor((y_m - grid.origin_y_m) / grid.cell_m)
        col = math.floor((x_m - grid.origin_x_m) / grid.cell_m)
        r, c = row - self.row0, col - self.col0
        return (0 <= row < grid.shape[0] and 0 <= col < grid.shape[1] and 0 <= r < self.reachable.shape[0]
                and 0 <= c < self.reachable.shape[1] and bool(self.reachable[r, c]))


def frontier_regions(grid: VisibilityGrid, x_m: float, y_m: float, *, clearance_m: float,
                     min_cells: int, passable: Passage | None = None, band: BoolArray | None = None,
                     most: int | None = None, tiles: FrontierTiles | None = None) -> Frontiers:
    """Clusters of reachable free cells that border unseen space (where a new view would reveal most).

    A cell is *passable* when the robot's disc fits there (``passage``: seen, not occupied, the
    robot's clearance from every occupied cell, exact Euclidean distance); the robot reaches
    the passable cells 8-connected to its own (or to the nearest passable cell within two clearances
    of it), so a frontier is never behind a wall. A *frontier* cell is a reachable cell with an
    unseen cell within ``2 ceil(clearance / cell) + 2`` 4-connected steps over seen-free cells (a
    narrow sight line into unseen space ends there, walls do not let it through); frontier cells are
    clustered 8-connected and clusters of fewer than ``min_cells`` are dropped. Computed on the
    window of the seen cells only.

    Args:
        grid: The visibility grid.
        x_m: Robot x, believed frame, metres.
        y_m: Robot y, metres.
        clearance_m: Distance to keep from occupied cells, metres (the robot radius).
        min_cells: Smallest cluster kept, cells.
        passable: ``passage(grid, radius_m=clearance_m)`` if already computed.
        band: Shape of the grid: ``frontier_band`` of the whole grid if already computed
            (``gridstate.GridState.band``).
        most: Only the ``most`` largest clusters (None: all of them).
        tiles: The grid's tiles of ``passable`` and ``band`` (``gridstate.GridState.tiles``): the
            same components from the tiles a sweep changed (``tiles.reachable_clusters``), not
            from a flood fill and a labelling of the whole window.

    Returns:
        The frontiers (no points when nothing is seen or the robot is not on a passable cell).
    """
    empty = Frontiers(np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros((0, 0), dtype=bool), 0, 0)
    if passable is None:
        passable = passage(grid, radius_m=clearance_m)
    if passable.ok.size == 0:
        return empty
    r0, c0 = passable.row0, passable.col0
    r1, c1 = r0 + passable.ok.shape[0], c0 + passable.ok.shape[1]
    k = int(math.ceil(clearance_m / grid.cell_m))
    rr, cc, inside = grid.cells(np.array([x_m]), np.array([y_m]))
    if not inside[0]:
        return empty
    ok = passable.ok
    rr0, cc0 = int(rr[0]) - r0, int(cc[0]) - c0
    reach = int(math.ceil(2.0 * max(clearance_m, grid.cell_m) / grid.cell_m))
    lo_r, lo_c = max(0, rr0 - reach), max(0, cc0 - reach)
    hits = np.argwhere(ok[lo_r:rr0 + reach + 1, lo_c:cc0 + reach + 1])
    if hits.size == 0:
        return empty
    d2 = (hits[:, 0] + lo_r - rr0) ** 2 + (hits[:, 1] + lo_c - cc0) ** 2
    own_r, own_c = (int(v) for v in hits[int(np.argmin(d2))])
    reachable: BoolArray | TiledReach
    clusters: Iterable[IntArray]
    if tiles is not None:
        reachable, clusters = reachable_clusters(tiles, own_r + lo_r + r0, own_c + lo_c + c0, (r0, r1, c0, c1),
                                                 min_cells=min_cells, most=most)
    else:
        reachable = _component8(ok, own_r + lo_r, own_c + lo_c)
        if band is None:
            grown = frontier_band(grid.seen[r0:r1, c0:c1], grid.occ[r0:r1, c0:c1] > 0,
                                  opaque_cells(grid)[r0:r1, c0:c1], iterations=2 * k + 2)
        else:
            grown = band[r0:r1, c0:c1]
        clusters = _clusters_by_size(reachable & grown)
    points, kept = [], []
    w = c1 - c0
    for members in clusters:
        if members.size < min_cells or (most is not None and len(kept) >= most):
            break
        size = members.size
        best = int(cellgraph.central_cell(members, w))  # of the cells nearest the centroid, the first (raster order)
        br, bc = divmod(best, w)
        points.append((grid.origin_x_m + (bc + c0 + 0.5) * grid.cell_m,
                       grid.origin_y_m + (br + r0 + 0.5) * grid.cell_m))
        kept.append(size)
    pts = np.array(points, dtype=np.float64).reshape(-1, 2)
    return Frontiers(pts, np.array(kept, dtype=np.int64), reachable, r0, c0)


def frontier_band(seen: BoolArray, occupied: BoolArray, closed: BoolArray, *, iterations: int) -> BoolArray:
    """The cells within ``iterations`` 4-connected steps of unseen space over seen-free cells not ``closed``.

    Unseen space grows toward the robot through cells no nearer than a cell to an occupied one
    (``closed``: the occupied cells dilated by one): a wall the beams hit every few centimetres has
    one- and two-cell holes, and the unseen space behind it must not leak through them into the
    room (measured on warehouse_mini: frontiers along its walls kept the robot driving 27 m after
    98.7 % coverage). A cell's value depends on the cells within ``iterations`` steps only, so a
    window gives the same cells as the whole grid wherever the window holds those.
    """
    unseen = ~seen
    return _geodesic_dilation(unseen, (unseen | ~occupied) & ~closed, iterations=iterations)


_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=np.uint8)


def _dilate(mask: BoolArray, structure: BoolArray) -> BoolArray:
    """Binary dilation by a symmetric ``structure`` (nothing beyond the border): ``ndimage.binary_dilation``."""
    return cv2.dilate(mask.astype(np.uint8), structure.astype(np.uint8), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0).astype(bool)


def _geodesic_dilation(seed: BoolArray, mask: BoolArray, *, iterations: int) -> BoolArray:
    """``ndimage.binary_dilation(seed, 4-connected, iterations, mask=mask)``: grow ``seed`` inside ``mask``.

    Compiled (``cellgraph.grow4``): a breadth-first search from the seed's border.
    """
    return cellgraph.grow4(seed, mask, iterations)


def _components8(mask: BoolArray) -> npt.NDArray[np.int32]:
    """8-connected components of ``mask`` (0: not in it), numbered as OpenCV does."""
    if mask.size == 0:
        return np.zeros(mask.shape, dtype=np.int32)
    _, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    return np.asarray(labels, dtype=np.int32)


def _component8(mask: BoolArray, row: int, col: int) -> BoolArray:
    """The cells of ``mask`` 8-connected to the cell ``(row, col)`` (a cell of it): a flood fill.

    The same cells as ``_components8(mask) == _components8(mask)[row, col]``, in time proportional
    to the component rather than the window.
    """
    h, w = mask.shape
    filled = np.zeros((h + 2, w + 2), dtype=np.uint8)
    cv2.floodFill(mask.astype(np.uint8), filled, (col, row), 1, 0, 0, 8 | cv2.FLOODFILL_MASK_ONLY | (1 << 8))
    return filled[1:-1, 1:-1].view(bool)


def _clusters_by_size(mask: BoolArray) -> Iterator[IntArray]:
    """The 8-connected clusters of ``mask``, largest first: the flat indices of each one's cells, in raster order.

    A generator: a cluster's cells are sliced out only when it is asked for.

    Clusters of one size come in the order of their first cell (raster order), as a numbering
    (``ndimage.label``'s, by first cell) sorted stably by size would give them. The clusters are
    those of a compiled union-find over the mask's cells (``cellgraph.components8``: a few
    per cent of a building's window), which also groups the cells; OpenCV's labelling of the
    whole window and the sort of the labels took 2-3 ms a step at 1,000 places.
    """
    cells, starts = cellgraph.components8(mask)
    ranked = np.argsort(-np.diff(starts), kind="stable")
    for g in ranked:
        yield cells[starts[g]:starts[g + 1]]


def looked_at(editor: MapEditor, grid: VisibilityGrid, x_m: float, y_m: float, radius_m: float) -> bool:
    """Whether a visited place within ``radius_m`` of (x_m, y_m) saw it over seen, unoccupied cells.

    Every cell on the straight line between them (sampled every half cell) must be seen and none
    occupied. A frontier the robot swept from so close in plain view still borders unseen cells only if
    they cannot be seen (inside an obstacle, behind a face the beams graze): measured on the
    bookstore, such frontiers' floors of up to 17 nats drew the robot 90 m after 99.7 % of the
    coverage ceiling, for 0.3 % more.
    """
    if radius_m <= 0:
        return False
    cell = grid.cell_m
    rows, cols = grid.shape
    for place in editor.near(x_m, y_m, radius_m):
        if not editor.visited(place):
            continue
        px, py = float(editor.xy[place, 0]), float(editor.xy[place, 1])
        n = max(2, int(math.ceil(2.0 * math.hypot(x_m - px, y_m - py) / cell)) + 1)
        t = np.linspace(0.0, 1.0, n)
        r = np.floor((py + t * (y_m - py) - grid.origin_y_m) / cell).astype(np.int64)
        c = np.floor((px + t * (x_m - px) - grid.origin_x_m) / cell).astype(np.int64)
        if r.min() < 0 or c.min() < 0 or r.max() >= rows or c.max() >= cols:
            continue
        if bool(np.all(grid.seen[r, c])) and not bool(np.any(grid.occ[r, c] > 0)):
            return True
    return False


def frontier_length_m(cells: int, cell_m: float, config: BeliefConfig) -> float:
    """The length of a frontier cluster of ``cells`` cells: its area over the width of the frontier band.

    The band is the reachable cells within ``2 ceil(radius / cell) + 2`` cells of unseen space
    (``frontier_regions``), so its width in metres depends on the cell size; the length does not.

    Examples:
        >>> from services.belief.config import BeliefConfig
        >>> round(frontier_length_m(60, 0.2, BeliefConfig()), 3), round(frontier_length_m(480, 0.05, BeliefConfig()), 3)
        (2.0, 2.0)
    """
    band_cells = 2 * math.ceil(config.body.radius_m / cell_m - 1e-9) + 2
    return cells * cell_m / band_cells


def link_frontiers(editor: MapEditor, grid: VisibilityGrid | None, x_m: float, y_m: float,
                   linked: frozenset[tuple[int, int]], config: BeliefConfig, *, passable: Passage | None = None,
                   band: BoolArray | None = None,
                   tiles: FrontierTiles | None = None) -> tuple[frozenset[tuple[int, int]], dict[int, float]]:
    """Make the grid's reachable frontier regions places the planner can reach, in place on ``editor``.

    The place graph only grows along free sectors from where the robot stood, so unseen space can
    sit behind a *hole*: a chain of hypothetical places no reachable place has a transition into
    (its visited neighbour only has BLOCKED counts that way, from the coarse sector distances). The
    grid knows better. For each frontier cluster (``visibility.frontier_regions``: seen-free cells
    with the robot's clearance, connected to the robot, next to unseen cells), largest first:

    - its place is the nearest place within the influence radius of the cluster's point that was a
      frontier place before, else the nearest place, else a new hypothetical place there (a visited
      one: nothing to do);
    - the nearest visited place within ``frontier_link_m`` along reachable cells
      (``geodesic.geodesic_paths``) is chained to it: places every ``step_m`` along the path (merged with a
      place within the influence radius: this re-links an orphaned chain), each consecutive pair
      getting the predicted rates, the forward count raised to at least the row's BLOCKED count so
      the link is not below the planner's reachability cut-off;
    - each (visited, frontier) pair once (``linked``): a move that failed there is not re-predicted;
    - the frontier place's novelty is at least ``frontier_depth_m`` times the cluster's length
      (``frontier_length_m``: its area over the band's width), m², while the cluster exists and
      the place is unvisited (once visited, the frontier is the ray casting's alone: every
      frontier is worth one visit at most).

    Args:
        editor: The map being edited.
        grid: The grid after this step's sweep (None: nothing happens).
        x_m: Robot x, believed frame, metres.
        y_m: Robot y, metres.
        linked: Pairs chained before.
        config: ``frontier_*``, ``body``, ``influence_radius_m``, ``learning``.
        passable: ``passage(grid, radius_m=body.radius_m)`` if already computed.
        band: The grid's frontier band if already computed (``frontier_regions``).
        tiles: The grid's tiles of both (``frontier_regions``).

    Returns:
        ``linked`` plus the pairs chained now, and the novelty floor of the frontier places (m²).
    """
    if grid is None or not config.frontier_places or config.frontier_max == 0:
        return linked, {}
    if passable is None:
        passable = passage(grid, radius_m=config.body.radius_m)
    fr = frontier_regions(grid, x_m, y_m, clearance_m=config.body.radius_m, min_cells=config.frontier_min_cells,
                          passable=passable, band=band, most=config.frontier_max, tiles=tiles)
    if len(fr.points) == 0:
        return linked, {}
    out = set(linked)
    floors: dict[int, float] = {}
    visited = editor.visited_ids()
    targets = {t for _, t in out}
    todo: list[tuple[int, float, float, int]] = []
    for (px, py), size in zip(fr.points[: config.frontier_max], fr.sizes[: config.frontier_max], strict=True):
        close = editor.near(float(px), float(py), config.influence_radius_m)
        before = [c for c in close if c in targets]
        target = before[0] if before else (close[0] if close else -1)
        if target >= 0 and editor.visited(target):
            continue
        if target in targets:  # chained before: no new path search (the costly part) while still reachable
            if not fr.reaches(grid, float(editor.xy[target, 0]), float(editor.xy[target, 1])):
                continue
            if not looked_at(editor, grid, float(px), float(py), config.frontier_looked_m):
                floors[target] = max(floors.get(target, 0.0),
                                     config.frontier_depth_m * frontier_length_m(int(size), grid.cell_m, config))
            continue
        todo.append((target, float(px), float(py), int(size)))
    if not todo or visited.size == 0:
        return linked, floors
    paths = geodesic_paths(fr, grid, editor.xy[visited], np.array([(x, y) for _, x, y, _ in todo]),
                           limit_m=config.frontier_link_m)
    for (target, px, py, size), found in zip(todo, paths, strict=True):
        if found is None:
            continue
        source = int(visited[found[0]])
        if target < 0:
            target = editor.add_place(px, py, visited=False)
        if not looked_at(editor, grid, px, py, config.frontier_looked_m):
            floors[target] = max(floors.get(target, 0.0),
                                 config.frontier_depth_m * frontier_length_m(size, grid.cell_m, config))
        if (source, target) not in out:
            out.add((source, target))
            chain_places(editor, source, target, found[1], config, passable=passable)
    return frozenset(out), floors


def chain_places(editor: MapEditor, source: int, target: int, path: FloatArray, config: BeliefConfig, *,
                 passable: Passage | None = None) -> None:
    """Predicted transitions source -> target along a grid path (shape (k, 2), metres), a place every ``step_m``.

    A point of the path becomes the nearest place within the influence radius if the way to it is
    passable (``passable``: not a place behind the wall the path runs along), else a new one.
    """
    n = config.body.sector_count
    rates = config.learning
    kw = {"max_targets": config.max_targets, "count_cap": config.count_cap}
    seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(along[-1])
    hops = max(1, int(math.ceil(total / config.body.step_m - 0.25)))
    nodes = [source]
    for j in range(1, hops):
        k = min(int(np.searchsorted(along, total * j / hops)), len(path) - 1)
        x, y = float(path[k, 0]), float(path[k, 1])
        close = [c for c in editor.near(x, y, config.influence_radius_m)
                 if passable is None or passable.clear((x, y), (float(editor.xy[c, 0]), float(editor.xy[c, 1])))]
        node = close[0] if close else editor.add_place(x, y, visited=False)
        if node != nodes[-1] and node != target:
            nodes.append(node)
    nodes.append(target)
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        vx, vy = editor.xy[b] - editor.xy[a]
        act = sector_of(math.atan2(vy, vx), n)
        back = reverse_action(act, n)
        for frm, to, action, rate in ((a, b, act, rates.predicted_forward), (b, a, back, rates.predicted_reverse)):
            row = dict(editor.row(frm, action))
            need = max(rate, row.get(BLOCKED, 0.0) - row.get(to, 0.0))
            editor.update_row(frm, action, to, need, **kw)
