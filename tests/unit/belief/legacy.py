"""The belief's lidar stages as they were before issue 14's rewrites: the reference the new code is checked against.

Copied from the code of the belief at commit 0e3f4e2 (``novelty.expected_novelty`` and
``opaque_mask``, ``frontiers.frontier_regions``), unchanged but for names, so that tests can run the
old and the new path on the same real grids and compare.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
from scipy import ndimage

from services.belief.frontiers import Frontiers
from services.belief.graph import BoolArray, FloatArray, IntArray
from services.belief.novelty import RayFan
from services.belief.passage import Passage
from services.belief.visibility import VisibilityGrid


def opaque_mask(grid: VisibilityGrid) -> BoolArray:
    """Occupied cells dilated by one cell (3 x 3), over the whole grid."""
    occupied = grid.occ > 0
    if not occupied.any():
        return occupied
    return np.asarray(ndimage.binary_dilation(occupied, structure=np.ones((3, 3), dtype=bool)), dtype=bool)


def expected_novelty(grid: VisibilityGrid, xy: FloatArray, fan: RayFan, *,
                     opaque: BoolArray | None = None) -> FloatArray:
    """Unknown area visible from each point: the (points, rays, samples) numpy version."""
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros(0)
    if opaque is None:
        opaque = opaque_mask(grid)
    sx = pts[:, 0, None, None] + fan.dx[None, :, :]
    sy = pts[:, 1, None, None] + fan.dy[None, :, :]
    rows, cols, inside = grid.cells(sx, sy)
    block = opaque[rows, cols] & inside
    block[:, :, : fan.opaque_from] = False
    visible = ~np.logical_or.accumulate(block, axis=2)
    unknown = ~(grid.seen[rows, cols] & inside)
    return np.einsum("prs,s->p", (visible & unknown).astype(np.float64), fan.area)


def _own_component(labels: IntArray, grid: VisibilityGrid, x_m: float, y_m: float, r0: int, c0: int,
                   clearance_m: float) -> BoolArray | None:
    """The labelled component the robot is in (or nearest within two clearances), None if none."""
    rr, cc, inside = grid.cells(np.array([x_m]), np.array([y_m]))
    if not inside[0]:
        return None
    rr0, cc0 = int(rr[0]) - r0, int(cc[0]) - c0
    reach = int(math.ceil(2.0 * max(clearance_m, grid.cell_m) / grid.cell_m))
    lo_r, lo_c = max(0, rr0 - reach), max(0, cc0 - reach)
    patch = labels[lo_r:rr0 + reach + 1, lo_c:cc0 + reach + 1]
    hits = np.argwhere(patch > 0)
    if hits.size == 0:
        return None
    d2 = (hits[:, 0] + lo_r - rr0) ** 2 + (hits[:, 1] + lo_c - cc0) ** 2
    return labels == int(patch[tuple(hits[int(np.argmin(d2))])])


def frontier_regions(grid: VisibilityGrid, x_m: float, y_m: float, *, clearance_m: float,
                     min_cells: int) -> Frontiers:
    """Reachable frontier clusters, scipy.ndimage version."""
    empty = Frontiers(np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros((0, 0), dtype=bool), 0, 0)
    seen_rows = np.flatnonzero(grid.seen.any(axis=1))
    if seen_rows.size == 0:
        return empty
    seen_cols = np.flatnonzero(grid.seen.any(axis=0))
    h, w = grid.shape
    r0, r1 = max(0, int(seen_rows[0]) - 1), min(h, int(seen_rows[-1]) + 2)
    c0, c1 = max(0, int(seen_cols[0]) - 1), min(w, int(seen_cols[-1]) + 2)
    seen = grid.seen[r0:r1, c0:c1]
    occupied = grid.occ[r0:r1, c0:c1] > 0
    k = int(math.ceil(clearance_m / grid.cell_m))
    if k > 0 and occupied.any():
        yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
        disc = (xx * xx + yy * yy) * grid.cell_m**2 <= clearance_m**2 + 1e-9
        blocked = ndimage.binary_dilation(occupied, structure=disc)
    else:
        blocked = occupied
    passable = seen & ~np.asarray(blocked, dtype=bool)
    labels, _count = cast(tuple[IntArray, int], ndimage.label(passable, structure=np.ones((3, 3), dtype=bool)))
    reachable = _own_component(labels, grid, x_m, y_m, r0, c0, clearance_m)
    if reachable is None:
        return empty
    unseen = ~seen
    grown = np.asarray(ndimage.binary_dilation(unseen, structure=ndimage.generate_binary_structure(2, 1),
                                               iterations=2 * k + 2, mask=unseen | ~occupied), dtype=bool)
    frontier = reachable & grown
    flabels, fcount = cast(tuple[IntArray, int], ndimage.label(frontier, structure=np.ones((3, 3), dtype=bool)))
    if fcount == 0:
        return Frontiers(empty.points, empty.sizes, reachable, r0, c0)
    sizes = np.bincount(flabels.reshape(-1), minlength=fcount + 1)
    fr, fc = np.nonzero(flabels)
    lab = flabels[fr, fc]
    cy = np.bincount(lab, weights=fr, minlength=fcount + 1)
    cx = np.bincount(lab, weights=fc, minlength=fcount + 1)
    points, kept = [], []
    for j in np.argsort(-sizes[1:], kind="stable") + 1:
        if sizes[j] < min_cells:
            break
        members = lab == j
        mr, mc = fr[members], fc[members]
        best = int(np.argmin((mr - cy[j] / sizes[j]) ** 2 + (mc - cx[j] / sizes[j]) ** 2))
        points.append((grid.origin_x_m + (mc[best] + c0 + 0.5) * grid.cell_m,
                       grid.origin_y_m + (mr[best] + r0 + 0.5) * grid.cell_m))
        kept.append(int(sizes[j]))
    pts = np.array(points, dtype=np.float64).reshape(-1, 2)
    return Frontiers(pts, np.array(kept, dtype=np.int64), reachable, r0, c0)


def geodesic_graph(fr: Frontiers, cell_m: float) -> object:
    """The reachable cells' graph of ``frontiers.geodesic_paths``, built through a COO matrix as before."""
    from scipy.sparse import coo_matrix

    h, w = fr.reachable.shape
    idx = np.full(h * w, -1, dtype=np.int64)
    flat = np.flatnonzero(fr.reachable.reshape(-1))
    idx[flat] = np.arange(flat.size)
    rr, cc = np.divmod(flat, w)
    src, dst, wt = [], [], []
    for dr, dc, length in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2.0)), (1, -1, math.sqrt(2.0))):
        r2, c2 = rr + dr, cc + dc
        ok = (r2 < h) & (c2 >= 0) & (c2 < w)
        j = np.full(flat.size, -1, dtype=np.int64)
        j[ok] = idx[r2[ok] * w + c2[ok]]
        ok = j >= 0
        src.append(np.arange(flat.size)[ok])
        dst.append(j[ok])
        wt.append(np.full(int(ok.sum()), length * cell_m))
    s, d, wgt = np.concatenate(src), np.concatenate(dst), np.concatenate(wt)
    return coo_matrix((wgt, (s, d)), shape=(flat.size, flat.size)).tocsr()


def frontier_regions_labelled(grid: VisibilityGrid, x_m: float, y_m: float, *, clearance_m: float,
                              min_cells: int) -> Frontiers:
    """``frontiers.frontier_regions`` as it was at 4b6ed56 (issue 14): every component labelled, then sorted.

    The whole window's passable cells labelled (``ndimage.label``, 8-connected), the frontier band
    dilated over the window, the frontier cells labelled and grouped by a sort: the reference the
    flood fill and the grouping of ``_clusters_by_size`` are checked against.
    """
    from services.belief.frontiers import frontier_band
    from services.belief.passage import passage
    from services.belief.visibility import opaque_cells

    eight = np.ones((3, 3), dtype=bool)
    empty = Frontiers(np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros((0, 0), dtype=bool), 0, 0)
    passable = passage(grid, radius_m=clearance_m)
    if passable.ok.size == 0:
        return empty
    r0, c0 = passable.row0, passable.col0
    r1, c1 = r0 + passable.ok.shape[0], c0 + passable.ok.shape[1]
    k = int(math.ceil(clearance_m / grid.cell_m))
    labels, _ = cast(tuple[IntArray, int], ndimage.label(passable.ok, structure=eight))
    reachable = _own_component(labels, grid, x_m, y_m, r0, c0, clearance_m)
    if reachable is None:
        return empty
    grown = frontier_band(grid.seen[r0:r1, c0:c1], grid.occ[r0:r1, c0:c1] > 0, opaque_cells(grid)[r0:r1, c0:c1],
                          iterations=2 * k + 2)
    frontier = reachable & grown
    flab, _ = cast(tuple[IntArray, int], ndimage.label(frontier, structure=eight))
    fr, fc = np.nonzero(flab)
    lab = flab[fr, fc]
    fcount = int(flab.max()) if flab.size else 0
    if fcount == 0:
        return Frontiers(empty.points, empty.sizes, reachable, r0, c0)
    sizes = np.bincount(lab, minlength=fcount + 1)
    cy = np.bincount(lab, weights=fr, minlength=fcount + 1)
    cx = np.bincount(lab, weights=fc, minlength=fcount + 1)
    by_label = np.argsort(lab, kind="stable")
    starts = np.searchsorted(lab[by_label], np.arange(fcount + 2))
    points, kept = [], []
    for j in np.argsort(-sizes[1:], kind="stable") + 1:
        if sizes[j] < min_cells:
            break
        members = by_label[starts[j]:starts[j + 1]]
        mr, mc = fr[members], fc[members]
        best = int(np.argmin((mr - cy[j] / sizes[j]) ** 2 + (mc - cx[j] / sizes[j]) ** 2))
        points.append((grid.origin_x_m + (mc[best] + c0 + 0.5) * grid.cell_m,
                       grid.origin_y_m + (mr[best] + r0 + 0.5) * grid.cell_m))
        kept.append(int(sizes[j]))
    pts = np.array(points, dtype=np.float64).reshape(-1, 2)
    return Frontiers(pts, np.array(kept, dtype=np.int64), reachable, r0, c0)


def clear_many(p: Passage, x_m: float, y_m: float, offsets: FloatArray, *, skip_m: float = 0.0) -> BoolArray:
    """``passage.Passage.clear_many`` before it was compiled (issue 14): every sample of every segment at once."""
    offsets = np.asarray(offsets, dtype=np.float64).reshape(-1, 2)
    if offsets.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    length = np.hypot(offsets[:, 0], offsets[:, 1])
    samples = max(2, int(math.ceil(2.0 * float(length.max()) / p.cell_m)) + 1)
    t = np.linspace(0.0, 1.0, samples)
    px = x_m + offsets[:, 0, None] * t[None, :]
    py = y_m + offsets[:, 1, None] * t[None, :]
    ok = p.at(px, py)
    near = (length[:, None] * t[None, :]) < skip_m
    return np.all(ok | near, axis=1)
