"""Compiled loops of the 8-connected graph of grid cells the frontier paths are searched on (numba).

Pure: no I/O. ``distances`` and ``walk_back`` are the bounded search of ``geodesic`` (why they
give scipy's paths: its module docstring). ``forward_edges`` lists, cell by cell in node order,
the edges to the neighbours after it in raster order (right, then down-left, down, down-right of
the next row), as the three arrays of a canonical CSR matrix. Why compiled: the numpy version
built (nodes, 4) arrays of neighbour indices and masks, ~5 ms a step for the ~40k coarse cells of
a building's search box, for a loop that allocates nothing (numba, ``cache=True``: compiled once
per machine). The heap's and the union-find's helpers are inlined into their loops
(``inline="always"``: the same operations without a call, whose arrays in and out cost a
reference count each; the bounded search 28 % faster).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@njit(cache=True, nogil=True, fastmath=False)
def _edges(idx: IntArray, rr: IntArray, cc: IntArray, h: int, w: int, drs: IntArray, dcs: IntArray,
           lengths: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32],
                                                      npt.NDArray[np.float64]]:  # pragma: no cover - compiled
    n = rr.shape[0]
    k_count = drs.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int32)
    indices = np.empty(n * k_count, dtype=np.int32)
    data = np.empty(n * k_count, dtype=np.float64)
    m = 0
    for i in range(n):
        for k in range(k_count):
            r2 = rr[i] + drs[k]
            c2 = cc[i] + dcs[k]
            if r2 < h and c2 >= 0 and c2 < w:
                t = idx[r2 * w + c2]
                if t >= 0:
                    indices[m] = t
                    data[m] = lengths[k]
                    m += 1
        indptr[i + 1] = m
    return indptr, indices[:m].copy(), data[:m].copy()


def forward_edges(idx: IntArray, rr: IntArray, cc: IntArray, h: int, w: int,
                  steps: tuple[tuple[int, int, float], ...]) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32],
                                                                      npt.NDArray[np.float64]]:
    """``(indptr, indices, data)`` of the edges from each node to its later neighbours.

    Args:
        idx: Node of every cell of the window (flat, raster order), -1 for a cell not in the graph.
        rr: Row of every node, in node order.
        cc: Column of every node.
        h: Rows of the window.
        w: Columns.
        steps: ``(d_row, d_col, weight)`` of each neighbour, in the order of their indices
            (``d_row >= 0``).

    Returns:
        The CSR arrays: ``indptr`` (nodes + 1, int32), ``indices`` (int32) and ``data`` (the weights).
    """
    drs = np.array([s[0] for s in steps], dtype=np.int64)
    dcs = np.array([s[1] for s in steps], dtype=np.int64)
    lengths = np.array([s[2] for s in steps], dtype=np.float64)
    return _edges(np.ascontiguousarray(idx, dtype=np.int64), np.ascontiguousarray(rr, dtype=np.int64),
                  np.ascontiguousarray(cc, dtype=np.int64), int(h), int(w), drs, dcs, lengths)


_SLACK_M = 1e-9
"""Rounding allowance of the pruning bound, metres: pruning is safe, never tight (sums of ~100 steps err by ~1e-14)."""

_DR = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
_DC = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)
_DIAGONAL = np.array([False, True, False, True, False, True, False, True])


@njit(cache=True, nogil=True, fastmath=False, inline="always")
def _push(keys: FloatArray, cells: IntArray, n: int, key: float,
          cell: int) -> tuple[FloatArray, IntArray, int]:  # pragma: no cover - compiled
    """Add ``(key, cell)`` to the binary heap of the first ``n`` entries (grown when full)."""
    if n == keys.shape[0]:
        keys = np.concatenate((keys, np.empty_like(keys)))
        cells = np.concatenate((cells, np.empty_like(cells)))
    i = n
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        cells[i] = cells[parent]
        i = parent
    keys[i] = key
    cells[i] = cell
    return keys, cells, n + 1


@njit(cache=True, nogil=True, fastmath=False, inline="always")
def _pop(keys: FloatArray, cells: IntArray, n: int) -> int:  # pragma: no cover - compiled
    """Remove the least entry (moved to index ``n - 1``) of the heap of ``n`` entries; returns ``n - 1``."""
    n -= 1
    key, cell = keys[n], cells[n]
    top_key, top_cell = keys[0], cells[0]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= n:
            break
        if child + 1 < n and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= key:
            break
        keys[i] = keys[child]
        cells[i] = cells[child]
        i = child
    if n > 0:
        keys[i] = key
        cells[i] = cell
    keys[n] = top_key
    cells[n] = top_cell
    return n


@njit(cache=True, nogil=True, fastmath=False)
def distances(reach: BoolArray, src_r: IntArray, src_c: IntArray, tgt_r: IntArray, tgt_c: IntArray,
              orth_m: float, diag_m: float, limit_m: float) -> FloatArray:  # pragma: no cover - compiled
    """Distance from the nearest source of each cell that matters for a target within ``limit_m`` (``geodesic``).

    Args:
        reach: Shape (h, w): the cells of the graph.
        src_r: Rows of the source cells (cells of ``reach``).
        src_c: Their columns.
        tgt_r: Rows of the target cells (cells of ``reach``).
        tgt_c: Their columns.
        orth_m: Weight of an edge to a 4-neighbour, metres (the float scipy's graph holds).
        diag_m: Weight of a diagonal edge, metres.
        limit_m: No distance beyond this, metres.

    Returns:
        Shape (h, w): scipy's distance for every cell on a shortest path to a target within the
        limit and for their neighbours that are as near; an upper bound or inf elsewhere.
    """
    h, w = reach.shape
    dist = np.full((h, w), np.inf)
    settled = np.zeros((h, w), dtype=np.bool_)
    is_target = np.zeros((h, w), dtype=np.bool_)
    for k in range(tgt_r.shape[0]):
        is_target[tgt_r[k], tgt_c[k]] = True
    open_targets = np.ones(tgt_r.shape[0], dtype=np.bool_)
    remaining = tgt_r.shape[0]
    keys = np.empty(1024, dtype=np.float64)
    cells = np.empty(1024, dtype=np.int64)
    n = 0
    for k in range(src_r.shape[0]):
        if dist[src_r[k], src_c[k]] > 0.0:
            dist[src_r[k], src_c[k]] = 0.0
            keys, cells, n = _push(keys, cells, n, 0.0, src_r[k] * w + src_c[k])
    while n > 0 and remaining > 0:
        n = _pop(keys, cells, n)
        d, cell = keys[n], cells[n]
        r, c = cell // w, cell % w
        if settled[r, c] or d > dist[r, c]:
            continue
        settled[r, c] = True
        if is_target[r, c]:
            for k in range(tgt_r.shape[0]):
                if open_targets[k] and tgt_r[k] == r and tgt_c[k] == c:
                    open_targets[k] = False
                    remaining -= 1
        bound = np.inf
        for k in range(tgt_r.shape[0]):
            if open_targets[k]:
                dr, dc = abs(tgt_r[k] - r), abs(tgt_c[k] - c)
                lo, hi = min(dr, dc), max(dr, dc)
                bound = min(bound, lo * diag_m + (hi - lo) * orth_m)
        if d + bound > limit_m + _SLACK_M:
            continue
        for j in range(8):
            r2, c2 = r + _DR[j], c + _DC[j]
            if r2 < 0 or r2 >= h or c2 < 0 or c2 >= w or not reach[r2, c2] or settled[r2, c2]:
                continue
            nd = d + (diag_m if _DIAGONAL[j] else orth_m)
            if nd <= limit_m and nd < dist[r2, c2]:
                dist[r2, c2] = nd
                keys, cells, n = _push(keys, cells, n, nd, r2 * w + c2)
    return dist


@njit(cache=True, nogil=True, fastmath=False)
def walk_back(dist: FloatArray, reach: BoolArray, row: int, col: int, orth_m: float,
              diag_m: float) -> tuple[IntArray, bool]:  # pragma: no cover - compiled
    """The cells (flat, target first, source last) of scipy's predecessor chain from ``(row, col)``.

    Args:
        dist: ``distances`` (finite at ``(row, col)``).
        reach: The cells of the graph.
        row: The target's row.
        col: Its column.
        orth_m: Weight of a 4-neighbour edge, metres.
        diag_m: Weight of a diagonal edge, metres.

    Returns:
        The chain and True; or a partial chain and False when two neighbours of equal distance tie
        for a cell's predecessor (scipy's heap decides) or none is found.
    """
    h, w = reach.shape
    chain = [row * w + col]
    r, c = row, col
    while dist[r, c] > 0.0:
        best, best_d, tie = -1, np.inf, False
        for j in range(8):
            r2, c2 = r + _DR[j], c + _DC[j]
            if r2 < 0 or r2 >= h or c2 < 0 or c2 >= w or not reach[r2, c2]:
                continue
            du = dist[r2, c2]
            if du + (diag_m if _DIAGONAL[j] else orth_m) != dist[r, c]:
                continue
            if du < best_d:
                best, best_d, tie = r2 * w + c2, du, False
            elif du == best_d:
                tie = True
        if best < 0 or tie:
            return np.array(chain, dtype=np.int64), False
        chain.append(best)
        r, c = best // w, best % w
    return np.array(chain, dtype=np.int64), True


@njit(cache=True, nogil=True, fastmath=False, inline="always")
def _find(parent: IntArray, x: int) -> int:  # pragma: no cover - compiled
    """The root of ``x`` (the least cell of its set), halving the path on the way."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True, nogil=True, fastmath=False)
def _label8(flat: IntArray, w: int) -> tuple[IntArray, IntArray]:  # pragma: no cover - compiled
    n = flat.shape[0]
    parent = np.empty(n, dtype=np.int64)
    up = 0  # the first cell that may neighbour the current one from the row above
    row_start, row_end = 0, 0
    for k in range(n):
        f = flat[k]
        if f >= row_end:  # a division per row, not per cell
            row_start = (f // w) * w
            row_end = row_start + w
        c = f - row_start
        above = f - w
        while up < k and flat[up] < above - 1:
            up += 1
        nw = n_ = ne = -1  # the neighbours above: up-left, up, up-right
        j = up
        while j < k and flat[j] <= above + 1:
            d = flat[j] - above
            if d == -1 and c > 0:
                nw = j
            elif d == 0:
                n_ = j
            elif d == 1 and c < w - 1:
                ne = j
            j += 1
        # Cells 8-adjacent to each other are joined already: left with up-left and up (its up and
        # up-right), up with both of its sides.
        if k > 0 and c > 0 and flat[k - 1] == f - 1:  # left
            parent[k] = _find(parent, k - 1)
            if ne >= 0:
                _join(parent, ne, k)
        elif n_ >= 0:
            parent[k] = _find(parent, n_)
        elif nw >= 0:
            parent[k] = _find(parent, nw)
            if ne >= 0:
                _join(parent, ne, k)
        elif ne >= 0:
            parent[k] = _find(parent, ne)
        else:
            parent[k] = k
    label = np.empty(n, dtype=np.int64)
    count = 0
    for k in range(n):  # parent[k] <= k: a set's root is its first cell, labels go by first cell
        p = parent[parent[k]]
        parent[k] = p
        if p == k:
            label[k] = count
            count += 1
        else:
            label[k] = label[p]
    starts = np.zeros(count + 1, dtype=np.int64)
    for k in range(n):
        starts[label[k] + 1] += 1
    for g in range(count):
        starts[g + 1] += starts[g]
    fill = starts[:-1].copy()
    cells = np.empty(n, dtype=np.int64)
    for k in range(n):
        cells[fill[label[k]]] = flat[k]
        fill[label[k]] += 1
    return cells, starts


@njit(cache=True, nogil=True, fastmath=False, inline="always")
def _join(parent: IntArray, x: int, y: int) -> None:  # pragma: no cover - compiled
    """Merge the sets of ``x`` and ``y``; the least root stays the root."""
    a, b = _find(parent, x), _find(parent, y)
    if a < b:
        parent[b] = a
    elif b < a:
        parent[a] = b


def components8(mask: BoolArray) -> tuple[IntArray, IntArray]:
    """The 8-connected components of ``mask``: ``(cells, starts)``, a union-find over its cells only.

    Components come in the order of their first cell (raster order); ``cells[starts[g]:starts[g + 1]]``
    are the flat indices of component ``g``'s cells, in raster order (the numbering ``ndimage.label``
    gives, with each component's cells as ``np.flatnonzero(labels == g + 1)``). The cells of the
    row above a cell are found by a pointer that only moves forward over the sorted cells, so the
    work is that of the mask's cells, not of its window.
    """
    if mask.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64)
    return _label8(np.flatnonzero(mask.reshape(-1)), int(mask.shape[1]))


@njit(cache=True, nogil=True, fastmath=False)
def central_cell(members: IntArray, w: int) -> int:  # pragma: no cover - compiled
    """Of a cluster's cells (flat, rows of ``w`` cells, any order), the least of those nearest its centroid.

    The float operations of numpy's ``(rows - rows.sum() / n) ** 2 + (cols - cols.sum() / n) ** 2``
    (a square is a product), then the least cell of the least value: the same cell, without the
    temporaries (a Python loop over 24 clusters spent 0.5 ms a step on them).
    """
    n = members.shape[0]
    sr = 0
    sc = 0
    for k in range(n):
        sr += members[k] // w
        sc += members[k] % w
    mr = float(sr) / n
    mc = float(sc) / n
    best = -1
    best_far = np.inf
    for k in range(n):
        dr = float(members[k] // w) - mr
        dc = float(members[k] % w) - mc
        far = dr * dr + dc * dc
        if far < best_far or (far == best_far and members[k] < best):
            best, best_far = members[k], far
    return best


@njit(cache=True, nogil=True, fastmath=False)
def _grow4(seed: BoolArray, mask: BoolArray, iterations: int) -> BoolArray:  # pragma: no cover - compiled
    h, w = seed.shape
    out = np.empty((h, w), dtype=np.bool_)
    for r in range(h):
        for c in range(w):
            out[r, c] = seed[r, c]
    queue = np.empty(h * w, dtype=np.int64)  # every cell enters at most once
    n = 0
    for r in range(h):
        for c in range(w):
            if seed[r, c] and ((r > 0 and mask[r - 1, c] and not seed[r - 1, c])
                               or (r + 1 < h and mask[r + 1, c] and not seed[r + 1, c])
                               or (c > 0 and mask[r, c - 1] and not seed[r, c - 1])
                               or (c + 1 < w and mask[r, c + 1] and not seed[r, c + 1])):
                queue[n] = r * w + c
                n += 1
    head = 0
    for _ in range(iterations):
        end = n
        if head == end:
            break
        while head < end:
            cell = queue[head]
            head += 1
            r = cell // w
            c = cell - r * w
            for k in range(4):
                r2 = r + (-1 if k == 0 else (1 if k == 1 else 0))
                c2 = c + (-1 if k == 2 else (1 if k == 3 else 0))
                if 0 <= r2 < h and 0 <= c2 < w and mask[r2, c2] and not out[r2, c2]:
                    out[r2, c2] = True
                    queue[n] = r2 * w + c2
                    n += 1
    return out


def grow4(seed: BoolArray, mask: BoolArray, iterations: int) -> BoolArray:
    """``ndimage.binary_dilation(seed, 4-connected, iterations, mask=mask)``: ``seed`` grown inside ``mask``.

    A breadth-first search from the seed cells that border the mask, ``iterations`` layers deep:
    a cell of ``mask`` joins when a 4-connected path of at most ``iterations`` steps over ``mask``
    cells leads to it from a seed cell (the seed cells stay, in ``mask`` or not). The work is the
    seed's border and the cells it reaches, not ``iterations`` passes over the window (a frontier
    band of 12 steps was 36 OpenCV passes over a sweep's box, 1 ms a step at 1,000 places).
    """
    seed = np.ascontiguousarray(seed, dtype=np.bool_)
    if seed.size == 0:
        return seed.copy()
    return _grow4(seed, np.ascontiguousarray(mask, dtype=np.bool_), int(iterations))
