"""Compiled construction of the 8-connected graph of grid cells the frontier paths are searched on (numba).

Pure: no I/O. ``forward_edges`` lists, cell by cell in node order, the edges to the neighbours
after it in raster order (right, then down-left, down, down-right of the next row), as the three
arrays of a canonical CSR matrix. Why compiled: the numpy version built (nodes, 4) arrays of
neighbour indices and masks, ~5 ms a step for the ~40k coarse cells of a building's search box,
for a loop that allocates nothing (numba, ``cache=True``: compiled once per machine).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

IntArray = npt.NDArray[np.int64]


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
