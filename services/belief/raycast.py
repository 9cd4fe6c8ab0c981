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

``segments_clear`` is the loop of ``passage.Passage.clear_many`` (the same float operations, so
the same answers; it stops at a segment's first impassable sample): the expansion asks it ~70
times a step, and the numpy version spent ~70 us a call building its arrays of samples.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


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
    total, _ = screened_weights(xy, dx, dy, opaque_from, seen=seen, opaque=opaque, screen=opaque,
                                origin_x_m=origin_x_m, origin_y_m=origin_y_m, cell_m=cell_m)
    return total  # a screen of the opaque cells screens nothing: a ray stops at them first


@njit(cache=True, nogil=True, fastmath=False)
def _weights_screened(px: FloatArray, py: FloatArray, dx: FloatArray, dy: FloatArray, opaque_from: int,
                      seen: npt.NDArray[np.bool_], opaque: npt.NDArray[np.bool_], screen: npt.NDArray[np.bool_],
                      origin_x: float, origin_y: float, cell: float, out: IntArray,
                      out_open: IntArray) -> None:  # pragma: no cover - compiled
    h, w = seen.shape
    rays, samples = dx.shape
    for p in range(px.shape[0]):
        total = 0
        open_ = 0
        for r in range(rays):
            clear = False  # the ray has left the screen it may have started in
            screened = False  # ... and crossed one since
            for s in range(samples):
                row = math.floor((py[p] + dy[r, s] - origin_y) / cell)
                col = math.floor((px[p] + dx[r, s] - origin_x) / cell)
                if 0 <= row < h and 0 <= col < w:
                    if s >= opaque_from:
                        if opaque[row, col]:
                            break
                        if screen[row, col]:
                            screened = screened or clear
                        else:
                            clear = True
                    if not seen[row, col]:
                        total += 2 * s + 1
                        if not screened:
                            open_ += 2 * s + 1
                else:
                    total += 2 * s + 1
                    if not screened:
                        open_ += 2 * s + 1
        out[p] = total
        out_open[p] = open_


def screened_weights(xy: FloatArray, dx: FloatArray, dy: FloatArray, opaque_from: int, *,
                     seen: npt.NDArray[np.bool_], opaque: npt.NDArray[np.bool_], screen: npt.NDArray[np.bool_],
                     origin_x_m: float, origin_y_m: float, cell_m: float) -> tuple[IntArray, IntArray]:
    """``novelty_weights``, and the same sums over the samples before the ray crossed a ``screen`` cell.

    A ray that starts among screen cells (a point near a wall) is screened only by one it meets
    after it has left them. ``screen`` holds ``opaque`` (the wider disc around the same occupied
    cells), so the second sum is at most the first.

    Returns:
        ``(total, open)``, each shape (P,), non-negative integers.
    """
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pts), dtype=np.int64)
    out_open = np.zeros(len(pts), dtype=np.int64)
    if len(pts):
        _weights_screened(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                          np.ascontiguousarray(dx, dtype=np.float64), np.ascontiguousarray(dy, dtype=np.float64),
                          int(opaque_from), np.ascontiguousarray(seen, dtype=np.bool_),
                          np.ascontiguousarray(opaque, dtype=np.bool_), np.ascontiguousarray(screen, dtype=np.bool_),
                          float(origin_x_m), float(origin_y_m), float(cell_m), out, out_open)
    return out, out_open


@njit(cache=True, nogil=True, fastmath=False)
def _sweep_free_cells(x: float, y: float, cos: FloatArray, sin: FloatArray, limit: FloatArray, t: FloatArray,
                      origin_x: float, origin_y: float, cell: float, h: int,
                      w: int) -> tuple[IntArray, IntArray]:  # pragma: no cover - compiled
    rows = np.empty(cos.shape[0] * t.shape[0], dtype=np.int64)
    cols = np.empty(cos.shape[0] * t.shape[0], dtype=np.int64)
    n = 0
    for i in range(cos.shape[0]):
        for j in range(t.shape[0]):
            if not t[j] < limit[i]:
                break  # t ascends: every later sample is at or beyond the beam's end too
            row = math.floor((y + sin[i] * t[j] - origin_y) / cell)
            col = math.floor((x + cos[i] * t[j] - origin_x) / cell)
            if 0 <= row < h and 0 <= col < w:
                rows[n] = row
                cols[n] = col
                n += 1
    return rows[:n].copy(), cols[:n].copy()


def sweep_free_cells(x_m: float, y_m: float, cos: FloatArray, sin: FloatArray, limit_m: FloatArray, t_m: FloatArray,
                     *, origin_x_m: float, origin_y_m: float, cell_m: float,
                     shape: tuple[int, int]) -> tuple[IntArray, IntArray]:
    """Grid rows and columns of a sweep's samples before each beam's end, beam by beam (duplicates kept).

    The sample ``j`` of beam ``i`` lies at ``(x + cos[i] t[j], y + sin[i] t[j])`` and counts while
    ``t[j] < limit[i]``; its cell is ``floor((p - origin) / cell)``, the very float operations of
    ``VisibilityGrid.cells`` on numpy's ``x + cos[:, None] * t[None, :]``; samples outside the grid
    are left out.

    Args:
        x_m: Sensor x, metres.
        y_m: Sensor y, metres.
        cos: Shape (beams,): cosine of each beam's angle.
        sin: Shape (beams,): its sine.
        limit_m: Shape (beams,): samples at or beyond this distance are not free, metres.
        t_m: Shape (samples,), ascending: distances of the samples along a beam, metres.
        origin_x_m: The grid's origin x, metres.
        origin_y_m: Its origin y, metres.
        cell_m: Its cell side, metres.
        shape: Its (rows, cols).

    Returns:
        ``(rows, cols)`` of the free samples inside the grid, in beam then sample order.
    """
    def f64(a: FloatArray) -> FloatArray:
        return np.ascontiguousarray(a, dtype=np.float64)

    return _sweep_free_cells(float(x_m), float(y_m), f64(cos), f64(sin), f64(limit_m), f64(t_m), float(origin_x_m),
                             float(origin_y_m), float(cell_m), int(shape[0]), int(shape[1]))


@njit(cache=True, nogil=True, fastmath=False)
def segments_clear(ok: npt.NDArray[np.bool_], row0: int, col0: int, origin_x: float, origin_y: float, cell_m: float,
                   x_m: float, y_m: float, offsets: FloatArray,
                   skip_m: float) -> npt.NDArray[np.bool_]:  # pragma: no cover - compiled
    """``passage.Passage.clear_many``'s answer by its float operations, sample by sample, stopping at the first miss.

    Every segment is sampled at the same fractions ``np.linspace(0, 1, n)`` (``i / (n - 1)`` as
    numpy computes it: ``i * (1 / (n - 1))``, the last exactly 1), ``n`` from the longest segment.

    Args:
        ok: The passable cells of the window.
        row0: Grid row of the window's first row.
        col0: Grid column of its first column.
        origin_x: The grid's origin x, metres.
        origin_y: Its origin y, metres.
        cell_m: Its cell side, metres.
        x_m: Start x, metres.
        y_m: Start y, metres.
        offsets: Shape (M, 2), metres.
        skip_m: Samples nearer the start than this are not checked, metres.

    Returns:
        Shape (M,): True where every sample is on a passable cell (or nearer than ``skip_m``).
    """
    m = offsets.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    if m == 0:
        return out
    lengths = np.empty(m)
    longest = 0.0
    for k in range(m):
        lengths[k] = np.hypot(offsets[k, 0], offsets[k, 1])
        longest = max(longest, lengths[k])
    samples = max(2, int(math.ceil(2.0 * longest / cell_m)) + 1)
    step = 1.0 / (samples - 1)
    h, w = ok.shape
    for k in range(m):
        clear = True
        for i in range(samples):
            t = 1.0 if i == samples - 1 else i * step
            if lengths[k] * t < skip_m:
                continue
            r = int(math.floor(((y_m + offsets[k, 1] * t) - origin_y) / cell_m)) - row0
            c = int(math.floor(((x_m + offsets[k, 0] * t) - origin_x) / cell_m)) - col0
            if r < 0 or r >= h or c < 0 or c >= w or not ok[r, c]:
                clear = False
                break
        out[k] = clear
    return out


@njit(cache=True, nogil=True, fastmath=False)
def _apply_sweep(seen: npt.NDArray[np.bool_], occ: npt.NDArray[np.int8], was_seen: npt.NDArray[np.bool_],
                 free_r: IntArray, free_c: IntArray, hit_r: IntArray, hit_c: IntArray, hit: int,
                 clamp: int) -> tuple[IntArray, IntArray, int]:  # pragma: no cover - compiled
    n_free, n_hit = free_r.shape[0], hit_r.shape[0]
    flipped = np.empty(n_free + n_hit, dtype=np.int64)
    box = np.zeros(4, dtype=np.int64)
    if n_free + n_hit == 0:
        return flipped[:0].copy(), box, 0
    h, w = seen.shape
    r0, r1, c0, c1 = h, -1, w, -1
    for k in range(n_free):
        r0, r1, c0, c1 = min(r0, free_r[k]), max(r1, free_r[k]), min(c0, free_c[k]), max(c1, free_c[k])
    for k in range(n_hit):
        r0, r1, c0, c1 = min(r0, hit_r[k]), max(r1, hit_r[k]), min(c0, hit_c[k]), max(c1, hit_c[k])
    bw = c1 - c0 + 1
    done = np.zeros((r1 - r0 + 1) * bw, dtype=np.bool_)  # each cell once; a hit cell is not a free one
    n = 0
    delta = 0
    b0, b1, a0, a1 = h, -1, w, -1
    for k in range(n_hit + n_free):
        if k < n_hit:
            r, c = hit_r[k], hit_c[k]
        else:
            r, c = free_r[k - n_hit], free_c[k - n_hit]
        at = (r - r0) * bw + (c - c0)
        if done[at]:
            continue
        done[at] = True
        old = np.int64(occ[r, c])
        new = min(old + hit, clamp) if k < n_hit else max(old - 1, -clamp)
        occ[r, c] = new
        seen[r, c] = True
        turned = (old > 0) != (new > 0)
        if turned:
            flipped[n] = r * w + c
            n += 1
            delta += 1 if new > 0 else -1
        if turned or not was_seen[r, c]:
            b0, b1, a0, a1 = min(b0, r), max(b1, r), min(a0, c), max(a1, c)
    if b1 >= 0:
        box[0], box[1], box[2], box[3] = b0, b1 + 1, a0, a1 + 1
    return flipped[:n].copy(), box, delta


def apply_sweep(seen: npt.NDArray[np.bool_], occ: npt.NDArray[np.int8], was_seen: npt.NDArray[np.bool_],
                free: tuple[IntArray, IntArray], hits: tuple[IntArray, IntArray], *, hit: int,
                clamp: int) -> tuple[IntArray, tuple[int, int, int, int], int]:
    """Mark a sweep's cells seen and update their occupancy evidence, in place on ``seen`` and ``occ``.

    Each cell once: a hit cell (a beam's end point) gains ``hit`` up to ``clamp``, a free one
    (crossed by a beam, not a hit cell) loses 1 down to ``-clamp``; duplicates count once.

    Args:
        seen: The new grid's seen cells (a copy, written).
        occ: Its occupancy evidence (a copy, written).
        was_seen: The seen cells before the sweep (read only).
        free: ``(rows, cols)`` of the free samples inside the grid, duplicates allowed.
        hits: ``(rows, cols)`` of the end points inside the grid, duplicates allowed.
        hit: Evidence a hit adds.
        clamp: Bound of the evidence.

    Returns:
        The flat cells whose occupancy (``occ > 0``) flipped (no order), the half-open box
        ``(row0, row1, col0, col1)`` of those and of the cells seen for the first time
        (``(0, 0, 0, 0)`` for none), and the change of the occupied cells' count.
    """
    flipped, box, delta = _apply_sweep(seen, occ, was_seen, np.ascontiguousarray(free[0], dtype=np.int64),
                                       np.ascontiguousarray(free[1], dtype=np.int64),
                                       np.ascontiguousarray(hits[0], dtype=np.int64),
                                       np.ascontiguousarray(hits[1], dtype=np.int64), int(hit), int(clamp))
    return flipped, (int(box[0]), int(box[1]), int(box[2]), int(box[3])), int(delta)


@njit(cache=True, nogil=True, fastmath=False)
def _mark_new(window: npt.NDArray[np.bool_], inside: npt.NDArray[np.bool_]) -> IntArray:  # pragma: no cover - compiled
    h, w = inside.shape
    box = np.zeros(4, dtype=np.int64)
    r0, r1, c0, c1 = h, -1, w, -1
    for r in range(h):
        for c in range(w):
            if inside[r, c] and not window[r, c]:
                window[r, c] = True
                r0, r1, c0, c1 = min(r0, r), max(r1, r), min(c0, c), max(c1, c)
    if r1 >= 0:
        box[0], box[1], box[2], box[3] = r0, r1 + 1, c0, c1 + 1
    return box


def mark_new(window: npt.NDArray[np.bool_], inside: npt.NDArray[np.bool_]) -> tuple[int, int, int, int]:
    """``window |= inside`` in place; the half-open box of the cells that were not set before (zeros for none).

    One compiled pass instead of numpy's five over a sweep's polygon box (``inside & ~window``, the
    ``|=``, two ``any`` and their ``nonzero``).
    """
    box = _mark_new(window, np.ascontiguousarray(inside, dtype=np.bool_))
    return int(box[0]), int(box[1]), int(box[2]), int(box[3])
