"""The grid paths from visited places to frontiers: scipy's Dijkstra, or a search bounded by its targets.

Pure: no I/O. ``geodesic_paths`` wants, for each frontier target (``frontiers.link_frontiers``),
the path scipy's Dijkstra (``csgraph.dijkstra``, every visited place a source, ``min_only``,
``limit``) finds from the nearest source over the 8-connected reachable cells of a box,
predecessor by predecessor: the chain decides where the places along it go. That search settles
every cell within the limit of any source (~45k coarse cells at 1,000 places: ~6 ms, and ~3 ms
more to build and transpose its graph), though few targets are within the limit of any.

What the answer depends on. The distances are one number per cell whatever the order cells are
settled in: ``d(x) = min over neighbours u of fl(d(u) + w(u, x))``, the float additions scipy
does. The predecessor scipy keeps for ``x`` is the first settled neighbour ``u`` with
``fl(d(u) + w) == d(x)``: a later one replaces it only when strictly better. Cells are settled in
order of distance, so of those neighbours it is the one of least ``d(u)``; only two of equal
``d(u)`` (and so of equal edge weight) are ordered by the Fibonacci heap's internals, which
depend on every cell in the heap. ``cellgraph.walk_back`` follows that rule from the distances
and says when it meets such a tie; the caller then runs scipy's search itself (1 call in 56 on
office, 196 on campus, 298 on warehouse: the first 200-300 steps of ``benchmarks.drive``).

So the distances may come from any search that gets them right where they matter: the cells on
a shortest path to a target within the limit. ``cellgraph.distances`` is a Dijkstra that does not
expand a cell from which no target not yet settled is within the limit (its distance plus the
octile distance to the nearest such target, a lower bound of the grid path, is beyond it). Every
cell of a shortest path to a target within the limit is expanded before that target is settled
(its distance plus its way on is the target's distance), so those cells, and the neighbours that
tie for their predecessor, get scipy's distances; a target beyond the limit gets none (a pruned
search only finds longer paths). ``tests/unit/belief/test_geodesic.py`` compares the two on
random grids.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from services.belief import cellgraph
from services.belief.graph import BoolArray, FloatArray, IntArray
from services.belief.visibility import VisibilityGrid, block_max

if TYPE_CHECKING:
    from services.belief.frontiers import Frontiers


_FORWARD = ((0, 1, 1.0), (1, -1, math.sqrt(2.0)), (1, 0, 1.0), (1, 1, math.sqrt(2.0)))
"""A cell's edges to the cells after it (raster order), in the order of their indices: right, then the next row."""


def _grid_graph(idx: IntArray, rr: IntArray, cc: IntArray, h: int, w: int, *, cell_m: float) -> csr_matrix:
    """The 8-connected graph of cells as a canonical CSR matrix (each edge once, from the earlier cell).

    Args:
        idx: Node index of every cell of the window (flat), -1 for a cell not in the graph.
        rr: Row of every node, in node order (raster order).
        cc: Column of every node.
        h: Rows of the window.
        w: Columns.
        cell_m: Cell side: edges weigh ``cell_m`` (4-neighbours) or ``sqrt(2) cell_m``.

    Returns:
        Shape (nodes, nodes): the same matrix (indices sorted within rows) as a COO of the edges
        converted to CSR, built without the conversion (``cellgraph.forward_edges``, compiled).
    """
    n = rr.size
    steps = tuple((dr, dc, length * cell_m) for dr, dc, length in _FORWARD)
    indptr, indices, data = cellgraph.forward_edges(idx, rr, cc, h, w, steps)
    return csr_matrix((data, indices, indptr), shape=(n, n))


GEODESIC_CELL_M = 0.15
"""The paths to frontiers are searched on cells of about this side (whole multiples of the grid's).

Reachable cells on the two sides of a wall are at least 2 (radius + spare - cell / 2) = 0.47 m
apart (``passage``), and two neighbouring 0.15 m cells hold points at most 0.42 m apart, so the
coarse search joins no cells a wall separates; it visits 9 times fewer cells than the 0.05 m grid
(at 1,000 places the search took 144 ms a step).
"""


def geodesic_paths(fr: Frontiers, grid: VisibilityGrid, sources_xy: FloatArray, targets_xy: FloatArray, *,
                   limit_m: float) -> list[tuple[int, FloatArray] | None]:
    """Shortest paths over ``fr.reachable`` cells (8-connected) from the nearest source to each target.

    The paths scipy's Dijkstra finds from all the sources at once on the box of the targets
    (``_chains_scipy``), found by a search bounded by the targets (``_chains_bounded``: the same
    chains, cell for cell) unless two cells tie for a predecessor in a way only scipy's heap
    decides (then by scipy's search; module docstring).

    Args:
        fr: The frontiers (their ``reachable`` window).
        grid: The grid they were computed on.
        sources_xy: Shape (S, 2), believed frame, metres (e.g. visited places).
        targets_xy: Shape (T, 2), metres.
        limit_m: Paths longer than this are not searched, metres.

    Returns:
        Per target, ``(source index, waypoints)`` with waypoints of shape (k, 2), metres, from the
        source's cell centre to the target's, every cell on the way; None when no source is within
        ``limit_m`` or the target's (or every source's) cell is not reachable.
    """
    h, w = fr.reachable.shape
    sources_xy = np.asarray(sources_xy, dtype=np.float64).reshape(-1, 2)
    targets_xy = np.asarray(targets_xy, dtype=np.float64).reshape(-1, 2)
    out: list[tuple[int, FloatArray] | None] = [None] * len(targets_xy)
    if h == 0 or len(sources_xy) == 0 or len(targets_xy) == 0:
        return out
    f = max(1, int(GEODESIC_CELL_M / grid.cell_m + 1e-9))
    cell_m = grid.cell_m * f
    # A path no longer than the limit stays within the limit of its target: search that box only.
    tr, tc, t_in = grid.cells(targets_xy[:, 0], targets_xy[:, 1])
    if not t_in.any():
        return out
    margin = int(math.ceil(limit_m / cell_m)) + 2
    b0 = max(0, int((tr[t_in] - fr.row0).min()) // f - margin)
    b1 = min(-(-h // f), int((tr[t_in] - fr.row0).max()) // f + margin + 1)
    a0 = max(0, int((tc[t_in] - fr.col0).min()) // f - margin)
    a1 = min(-(-w // f), int((tc[t_in] - fr.col0).max()) // f + margin + 1)
    if b1 <= b0 or a1 <= a0:
        return out
    reach: BoolArray = fr.reachable[b0 * f:b1 * f, a0 * f:a1 * f]
    if f > 1:  # search on coarse cells: any reachable fine cell makes its coarse cell reachable
        reach = block_max(reach, f)
    reach = np.ascontiguousarray(reach)
    cw = int(reach.shape[1])

    def cell(xy: FloatArray) -> IntArray:
        r, c, inside = grid.cells(xy[:, 0], xy[:, 1])
        r, c = r - fr.row0, c - fr.col0
        ok = inside & (r >= 0) & (r < h) & (c >= 0) & (c < w)
        r, c = r // f - b0, c // f - a0
        ok &= (r >= 0) & (r < reach.shape[0]) & (c >= 0) & (c < cw)
        ok[ok] = reach[r[ok], c[ok]]
        return np.where(ok, r * cw + c, -1).astype(np.int64)

    src, tgt = cell(sources_xy), cell(targets_xy)
    if not (src >= 0).any():
        return out
    chains = _chains_bounded(reach, src, tgt, cell_m=cell_m, limit_m=limit_m)
    if chains is None:
        chains = _chains_scipy(reach, src, tgt, cell_m=cell_m, limit_m=limit_m)
    for t, found in enumerate(chains):
        if found is None:
            continue
        pr, pc = np.divmod(found[1], cw)
        pts = np.stack([grid.origin_x_m + fr.col0 * grid.cell_m + (pc + a0 + 0.5) * cell_m,
                        grid.origin_y_m + fr.row0 * grid.cell_m + (pr + b0 + 0.5) * cell_m], axis=1)
        out[t] = (found[0], pts)
    return out


Chains = list[tuple[int, IntArray] | None]
"""Per target: the source its path starts from (index) and the path's cells (flat, source first), or None."""


def _first_sources(src: IntArray) -> dict[int, int]:
    """The first source (index into ``src``) of each cell holding one (-1: not a cell)."""
    return {int(n): int(i) for i, n in reversed(list(enumerate(src.tolist()))) if n >= 0}


def _chains_scipy(reach: BoolArray, src: IntArray, tgt: IntArray, *, cell_m: float, limit_m: float) -> Chains:
    """The chains of scipy's Dijkstra from all the sources at once (``min_only``) over the cells of ``reach``.

    Args:
        reach: Shape (h, w): the cells of the graph (8-connected; edges weigh ``cell_m``, diagonals
            ``sqrt(2) cell_m``).
        src: Flat cell of each source, -1 for none (not a cell of ``reach``).
        tgt: Flat cell of each target, -1 for none.
        cell_m: Side of a cell, metres.
        limit_m: Longest path, metres.

    Returns:
        Per target, its chain (``Chains``) or None when no source is within the limit.
    """
    ch, cw = int(reach.shape[0]), int(reach.shape[1])
    idx = np.full(ch * cw, -1, dtype=np.int64)
    flat = np.flatnonzero(reach.reshape(-1))
    idx[flat] = np.arange(flat.size)
    rr, cc = np.divmod(flat, cw)
    graph = _grid_graph(idx, rr, cc, ch, cw, cell_m=cell_m)
    src_nodes = np.where(src >= 0, idx[np.maximum(src, 0)], -1)
    usable = np.flatnonzero(src_nodes >= 0)
    out: Chains = [None] * len(tgt)
    if usable.size == 0:
        return out
    dist, pred, origin = dijkstra(graph, directed=False, indices=src_nodes[usable], return_predecessors=True,
                                  min_only=True, limit=limit_m)
    first_source = _first_sources(src)
    for t, cell in enumerate(tgt.tolist()):
        tn = int(idx[cell]) if cell >= 0 else -1
        if tn < 0 or not np.isfinite(dist[tn]):
            continue
        chain = [tn]
        while pred[chain[-1]] >= 0:
            chain.append(int(pred[chain[-1]]))
        out[t] = (first_source[int(flat[origin[tn]])], flat[np.array(chain[::-1])])
    return out


def _chains_bounded(reach: BoolArray, src: IntArray, tgt: IntArray, *, cell_m: float,
                    limit_m: float) -> Chains | None:
    """``_chains_scipy``'s chains from a search bounded by the targets; None on a tie only its heap decides.

    The arguments are those of ``_chains_scipy``; the edge weights are the floats its graph holds
    (``cellgraph.distances`` and ``walk_back``, module docstring).
    """
    cw = int(reach.shape[1])
    orth_m, diag_m = 1.0 * cell_m, math.sqrt(2.0) * cell_m
    src_ok, tgt_ok = src[src >= 0], tgt[tgt >= 0]
    dist = cellgraph.distances(reach, src_ok // cw, src_ok % cw, tgt_ok // cw, tgt_ok % cw, orth_m, diag_m, limit_m)
    first_source = _first_sources(src)
    out: Chains = [None] * len(tgt)
    for t, cell in enumerate(tgt.tolist()):
        if cell < 0 or not np.isfinite(dist[cell // cw, cell % cw]):
            continue
        chain, resolved = cellgraph.walk_back(dist, reach, cell // cw, cell % cw, orth_m, diag_m)
        if not resolved:
            return None
        out[t] = (first_source[int(chain[-1])], chain[::-1].copy())
    return out
