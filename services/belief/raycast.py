"""Compiled ray casting over the visibility grid: the inner loop of the expected novelty (numba).

Pure: no I/O. ``novelty_weights`` walks every ray of a fan from every point, sample by sample,
until the first opaque cell (none in the first ``opaque_from`` samples, the point's own
neighbourhood), and adds ``2 s + 1`` for each sample ``s`` that is not seen (outside the grid
counts as not seen and not opaque). With samples at radii ``(s + 1/2) dr`` standing for
``r dtheta dr`` each, the unknown area a point sees is that integer times ``dtheta dr^2 / 2``:
an integer sum, exact whatever the order, so the result does not depend on how the work is split.

Why compiled: the numpy version built (points, rays, samples) arrays of cell indices and looked up
every sample, also those behind the first wall, with temporaries of ~10 MB per step; it was 60 %
of a belief step. The loop stops at the first wall and allocates nothing (numba, ``cache=True``:
compiled once per machine, then loaded).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@njit(cache=True, nogil=True, fastmath=False)
def _weights(px: FloatArray, py: FloatArray, dx: FloatArray, dy: FloatArray, opaque_from: int,
             seen: npt.NDArray[np.bool_], opaque: npt.NDArray[np.bool_], origin_x: float, origin_y: float,
             cell: float, out: IntArray) -> None:  # pragma: no cover - compiled
    h, w = seen.shape
    rays, samples = dx.shape
    for p in range(px.shape[0]):
        total = 0
        for r in range(rays):
            for s in range(samples):
                row = math.floor((py[p] + dy[r, s] - origin_y) / cell)
                col = math.floor((px[p] + dx[r, s] - origin_x) / cell)
                if 0 <= row < h and 0 <= col < w:
                    if s >= opaque_from and opaque[row, col]:
                        break
                    if not seen[row, col]:
                        total += 2 * s + 1
                else:
                    total += 2 * s + 1
        out[p] = total


def novelty_weights(xy: FloatArray, dx: FloatArray, dy: FloatArray, opaque_from: int, *,
                    seen: npt.NDArray[np.bool_], opaque: npt.NDArray[np.bool_], origin_x_m: float, origin_y_m: float,
                    cell_m: float) -> IntArray:
    """Per point, the sum of ``2 s + 1`` over the samples it sees that are not seen yet.

    Args:
        xy: Points, shape (P, 2), metres.
        dx: Sample offsets of the fan, shape (rays, samples), metres.
        dy: Same shape.
        opaque_from: Samples before this index never block.
        seen: The grid's seen cells, shape (rows, cols).
        opaque: Its opaque cells, same shape.
        origin_x_m: x of the lower-left corner of cell [0, 0], metres.
        origin_y_m: y of that corner, metres.
        cell_m: Cell side, metres.

    Returns:
        Shape (P,), non-negative integers.
    """
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pts), dtype=np.int64)
    if len(pts):
        _weights(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                 np.ascontiguousarray(dx, dtype=np.float64), np.ascontiguousarray(dy, dtype=np.float64),
                 int(opaque_from), np.ascontiguousarray(seen, dtype=np.bool_),
                 np.ascontiguousarray(opaque, dtype=np.bool_), float(origin_x_m), float(origin_y_m), float(cell_m), out)
    return out
