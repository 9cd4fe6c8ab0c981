"""What the lidar has seen, in the believed frame: the visibility grid and the scan match of the believed pose.

Pure: no I/O, no clock. The belief keeps a coarse visibility grid in the believed frame (cells of
``cell_m``, default 0.2 m):

- ``seen``: the cell was crossed by a beam, held a beam's end point or lay inside a sweep's polygon
  (between two beams' end points, as the simulator's coverage counts it; monotone: once seen, seen).
- ``occ``: a small signed evidence count per cell, +``hit`` for a beam ending in it, -1 for a beam
  crossing it, clamped to +-``clamp``; a cell is occupied when ``occ > 0``.
- ``opaque``: the occupied cells dilated by one cell (3 x 3), what stops a novelty ray and scores
  a scan match; kept up to date by ``integrate_scan`` around the cells whose occupancy flipped
  (the same array ``ndimage.binary_dilation`` gives, without a pass over the whole grid).

``integrate_observation`` adds one observation's sweep; ``match_scan`` / ``scan_correction`` lay a
sweep on the grid to correct odometry drift. What the grid implies for exploration lives in
``novelty`` (what each place would reveal) and ``frontiers`` (where seen meets unseen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from schemas.perception import Observation
from schemas.simulator import LaserScan
from schemas.sweep import sweep_cells
from services.belief.config import BeliefConfig
from services.belief.graph import readonly
from services.belief.raycast import apply_sweep, mark_new, sweep_free_cells

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
Int8Array = npt.NDArray[np.int8]

_HIT = 2
_CLAMP = 6


def scan_angles(scan: LaserScan) -> FloatArray:
    """Robot-frame angle of every beam of ``scan``, shape (beams,), radians."""
    return (scan.angle_min_rad + scan.angle_increment_rad * np.arange(scan.beam_count)).astype(np.float64)


@dataclass(frozen=True, slots=True)
class VisibilityGrid:
    """A square grid of what the lidar has seen (believed frame). Never mutated.

    Attributes:
        seen: Shape (rows, cols), True where a beam crossed or ended or inside a sweep polygon, row = y, column = x.
        occ: Shape (rows, cols), int8 occupancy evidence, occupied where > 0.
        origin_x_m: x of the lower-left corner of cell [0, 0], metres.
        origin_y_m: y of that corner, metres.
        cell_m: Cell side, metres.
        scans: Scans integrated.
        opaque: Shape (rows, cols), occupied cells dilated by one cell; None until first asked for
            (``opaque_cells``).
        changed: ``(row0, row1, col0, col1)``, half-open: the box of the cells whose seen or occupied
            state the sweep that made this grid flipped (empty when none did), relative to the grid it
            was integrated into (same shape and origin); None when not known (a new, grown or
            restored grid). What the grid implies (``gridstate``) is recomputed only there.
        occupied_count: How many cells are occupied (``occ > 0``), None when not counted yet
            (``occupied_cells``); kept up to date by ``integrate_scan`` from the cells that flipped.
    """

    seen: BoolArray
    occ: Int8Array
    origin_x_m: float
    origin_y_m: float
    cell_m: float
    scans: int = 0
    opaque: BoolArray | None = None
    changed: tuple[int, int, int, int] | None = None
    occupied_count: int | None = None

    @staticmethod
    def empty(centre_x_m: float, centre_y_m: float, *, extent_m: float, cell_m: float) -> VisibilityGrid:
        """An all-unknown grid of side ``extent_m`` centred on a point."""
        cells = int(math.ceil(extent_m / cell_m))
        half = cells * cell_m / 2.0
        return VisibilityGrid(seen=readonly(np.zeros((cells, cells), dtype=bool)),
                              occ=readonly(np.zeros((cells, cells), dtype=np.int8)),
                              origin_x_m=centre_x_m - half, origin_y_m=centre_y_m - half, cell_m=cell_m,
                              occupied_count=0)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.seen.shape  # type: ignore[return-value]

    def cells(self, x_m: FloatArray, y_m: FloatArray) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64],
                                                                  BoolArray]:
        """(rows, cols, inside) of points; rows/cols are clipped into the grid where outside."""
        rows = np.floor((np.asarray(y_m) - self.origin_y_m) / self.cell_m).astype(np.int64)
        cols = np.floor((np.asarray(x_m) - self.origin_x_m) / self.cell_m).astype(np.int64)
        h, w = self.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        return np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1), inside


_NEIGHBOURS = tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1))


def block_max(a: npt.NDArray[Any], f: int) -> npt.NDArray[Any]:
    """The maximum of each ``f`` x ``f`` block of the 2-D ``a`` (of a bool array: whether any cell is set).

    The last blocks are padded with zeros. Strided maxima: numpy's ``reshape(...).any(axis=(1, 3))``
    is about thirty times slower on a building's grid.

    Examples:
        >>> block_max(np.array([[0, 1, 0], [0, 0, 0], [2, 0, 0]], dtype=np.int8), 2).tolist()
        [[1, 0], [2, 0]]
    """
    h, w = a.shape
    ph, pw = (-h) % f, (-w) % f
    if ph or pw:
        a = np.pad(a, ((0, ph), (0, pw)))
    rows = a[0::f].copy()
    for k in range(1, f):
        np.maximum(rows, a[k::f], out=rows)
    out = rows[:, 0::f].copy()
    for k in range(1, f):
        np.maximum(out, rows[:, k::f], out=out)
    return out


def dilate_occupied(occupied: BoolArray) -> BoolArray:
    """Occupied cells dilated by one cell (3 x 3, nothing beyond the border), the whole grid."""
    if not occupied.any():
        return np.zeros_like(occupied)
    return np.asarray(ndimage.binary_dilation(occupied, structure=np.ones((3, 3), dtype=bool)), dtype=bool)


def occupied_cells(grid: VisibilityGrid) -> int:
    """``np.count_nonzero(grid.occ > 0)``: the grid's count when it carries one."""
    if grid.occupied_count is not None:
        return grid.occupied_count
    return int(np.count_nonzero(grid.occ > 0))


def opaque_cells(grid: VisibilityGrid) -> BoolArray:
    """``grid.opaque``, or the dilation of its occupied cells when the grid does not carry it."""
    if grid.opaque is not None:
        return grid.opaque
    return dilate_occupied(grid.occ > 0)


def _update_opaque(opaque: BoolArray, occ: Int8Array, flipped: npt.NDArray[np.int64]) -> BoolArray:
    """``dilate_occupied(occ > 0)`` from the old dilation, given the flat cells whose occupancy flipped.

    Nothing flipped: the old (read-only) array itself, not a copy.
    """
    if flipped.size == 0:
        return opaque
    out = opaque.copy()
    h, w = occ.shape
    fr, fc = np.divmod(flipped, w)
    rows = np.concatenate([fr + dr for dr, _ in _NEIGHBOURS])
    cols = np.concatenate([fc + dc for _, dc in _NEIGHBOURS])
    ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    cells = np.unique(rows[ok] * w + cols[ok])
    cr, cc = np.divmod(cells, w)
    value = np.zeros(cells.size, dtype=bool)
    for dr, dc in _NEIGHBOURS:
        r, c = cr + dr, cc + dc
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        value[inside] |= occ[r[inside], c[inside]] > 0
    out.reshape(-1)[cells] = value
    return out


def integrate_scan(grid: VisibilityGrid, ranges_m: FloatArray, angles_rad: FloatArray, *, x_m: float,
                   y_m: float, yaw_rad: float, range_min_m: float, range_max_m: float) -> VisibilityGrid:
    """The grid after one lidar sweep taken at (x, y, yaw) in the believed frame.

    Args:
        grid: The grid before (not modified).
        ranges_m: Shape (beams,), metres; below ``range_min_m`` (or 0) is a dropped beam, a reading
            at ``range_max_m`` had no return (free up to the range, no end point).
        angles_rad: Shape (beams,), robot frame.
        x_m: Sensor x, believed frame, metres.
        y_m: Sensor y, metres.
        yaw_rad: Robot heading in the believed frame, radians.
        range_min_m: Sensor minimum range, metres.
        range_max_m: Sensor maximum range, metres.

    Returns:
        The new grid.
    """
    r = np.asarray(ranges_m, dtype=np.float64)
    a = np.asarray(angles_rad, dtype=np.float64)
    ok = np.isfinite(r) & (r >= max(range_min_m, 1e-6))
    r, a = np.minimum(r[ok], range_max_m), a[ok] + yaw_rad
    if r.size == 0:
        return grid
    hit = r < range_max_m - 1e-6
    c = grid.cell_m
    t = np.arange(0.0, range_max_m, 0.5 * c)
    cos, sin = np.cos(a), np.sin(a)
    fr, fc = sweep_free_cells(x_m, y_m, cos, sin, r - 0.5 * c, t, origin_x_m=grid.origin_x_m,
                              origin_y_m=grid.origin_y_m, cell_m=c, shape=grid.shape)
    hr, hc, hin = grid.cells(x_m + cos[hit] * r[hit], y_m + sin[hit] * r[hit])
    seen = grid.seen.copy()
    occ = grid.occ.copy()
    filled = _fill_sweep(seen, grid, x_m, y_m, a, r)
    flipped, box, delta = apply_sweep(seen, occ, grid.seen, (fr, fc), (hr[hin], hc[hin]), hit=_HIT, clamp=_CLAMP)
    if grid.occupied_count is None:  # a restored grid: counted once
        count = int(np.count_nonzero(occ > 0))
    else:
        count = grid.occupied_count + delta
    if grid.opaque is None:
        opaque = dilate_occupied(occ > 0)
    else:
        opaque = _update_opaque(grid.opaque, occ, flipped)
    return VisibilityGrid(seen=readonly(seen), occ=readonly(occ), origin_x_m=grid.origin_x_m,
                          origin_y_m=grid.origin_y_m, cell_m=grid.cell_m, scans=grid.scans + 1,
                          opaque=readonly(opaque), changed=_union(box, filled),
                          occupied_count=count)


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The smallest half-open box holding boxes ``a`` and ``b`` (an empty box adds nothing)."""
    if a[0] >= a[1] or a[2] >= a[3]:
        return b
    if b[0] >= b[1] or b[2] >= b[3]:
        return a
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def _fill_sweep(seen: BoolArray, grid: VisibilityGrid, x_m: float, y_m: float, angles_rad: FloatArray,
                ranges_m: FloatArray) -> tuple[int, int, int, int]:
    """Mark seen, in place, the cells inside the sweep's polygon (``schemas.sweep``).

    Returns the half-open box of the cells it newly marked (``(0, 0, 0, 0)`` for none). Without it,
    on warehouse_large, frontier clusters of 1,700 cells grew in space the simulator's coverage
    (which fills the same polygon) counted as seen.
    """
    none = (0, 0, 0, 0)
    drawn = sweep_cells(seen.shape, origin_x_m=grid.origin_x_m, origin_y_m=grid.origin_y_m, cell_m=grid.cell_m,
                        x_m=x_m, y_m=y_m, angles_rad=angles_rad, ranges_m=ranges_m)
    if drawn is None:
        return none
    r0, c0, inside = drawn
    b0, b1, a0, a1 = mark_new(seen[r0:r0 + inside.shape[0], c0:c0 + inside.shape[1]], inside)
    if b1 <= b0:
        return none
    return r0 + b0, r0 + b1, c0 + a0, c0 + a1


def match_scan(grid: VisibilityGrid, ranges_m: FloatArray, angles_rad: FloatArray, *, x_m: float, y_m: float,
               yaw_rad: float, range_max_m: float, max_shift_m: float, shift_step_m: float, max_turn_rad: float,
               turn_step_rad: float, min_gain: float) -> tuple[float, float, float]:
    """The pose correction that best lays a sweep's end points on the grid's occupied cells.

    A brute-force correlative match: every (dx, dy, dyaw) on a small lattice is scored by the end
    points that fall on occupied cells (2 points) or next to one (1 point). The best offset is kept
    only if it beats no correction by ``min_gain`` of the end points, else (0, 0, 0).

    Args:
        grid: The grid the sweep is matched against.
        ranges_m: Shape (beams,), metres (beams without a return are ignored).
        angles_rad: Shape (beams,), robot frame.
        x_m: Believed x, metres.
        y_m: Believed y, metres.
        yaw_rad: Believed heading, radians.
        range_max_m: Sensor maximum range, metres.
        max_shift_m: Largest translation tried, metres.
        shift_step_m: Translation lattice step, metres.
        max_turn_rad: Largest rotation tried, radians.
        turn_step_rad: Rotation lattice step, radians.
        min_gain: Share of end points the best offset must gain over no correction.

    Returns:
        ``(dx_m, dy_m, dyaw_rad)`` to add to the believed pose.
    """
    r = np.asarray(ranges_m, dtype=np.float64)
    a = np.asarray(angles_rad, dtype=np.float64)
    ok = np.isfinite(r) & (r > 0.05) & (r < range_max_m - 1e-6)
    r, a = r[ok], a[ok]
    if r.size < 20 or occupied_cells(grid) < 50:
        return 0.0, 0.0, 0.0
    turns = np.arange(-max_turn_rad, max_turn_rad + 1e-9, turn_step_rad)
    shifts = np.arange(-max_shift_m, max_shift_m + 1e-9, shift_step_m)
    ex = r[None, :] * np.cos(a[None, :] + yaw_rad + turns[:, None])  # (T, B)
    ey = r[None, :] * np.sin(a[None, :] + yaw_rad + turns[:, None])
    sx = x_m + shifts[:, None, None, None] + ex[None, None, :, :]  # (X, 1, T, B)
    sy = y_m + shifts[None, :, None, None] + ey[None, None, :, :]  # (1, Y, T, B)
    sx, sy = np.broadcast_arrays(sx, sy)
    rows, cols, inside = grid.cells(sx, sy)
    score = (grid.occ[rows, cols] > 0).astype(np.int8) + opaque_cells(grid)[rows, cols].astype(np.int8)
    scores = (score * inside).sum(axis=3)  # (X, Y, T)
    zero = scores[len(shifts) // 2, len(shifts) // 2, len(turns) // 2]
    i, j, k = np.unravel_index(int(np.argmax(scores)), scores.shape)
    if scores[i, j, k] - zero < min_gain * 2 * r.size:
        return 0.0, 0.0, 0.0
    return float(shifts[i]), float(shifts[j]), float(turns[k])


def scan_correction(grid: VisibilityGrid, obs: Observation, x_m: float, y_m: float, yaw_rad: float,
                     config: BeliefConfig) -> tuple[float, float, float]:
    """Believed-pose correction from matching the sweep against the grid (``visibility.match_scan``)."""
    scan = obs.scan
    assert scan is not None
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)[:: config.scan_match_beam_stride]
    angles = scan_angles(scan)[:: config.scan_match_beam_stride]
    return match_scan(grid, ranges, angles, x_m=x_m, y_m=y_m, yaw_rad=yaw_rad, range_max_m=scan.range_max_m,
                      max_shift_m=config.scan_match_shift_m, shift_step_m=config.scan_match_shift_step_m,
                      max_turn_rad=config.scan_match_turn_rad, turn_step_rad=config.scan_match_turn_step_rad,
                      min_gain=config.scan_match_min_gain)


def grown_to_cover(grid: VisibilityGrid, x0_m: float, y0_m: float, x1_m: float, y1_m: float, *,
                   step_m: float) -> VisibilityGrid:
    """``grid``, or a larger one holding the same cells, so that the box ``[x0, x1] x [y0, y1]`` is inside it.

    A side the box crosses is moved out by what the box needs plus ``step_m`` (so that a robot
    walking along it does not grow the grid every step); the cells keep their lattice (the origin
    moves by whole cells) and the new cells are unknown. Nothing changes for a box inside.
    """
    h, w = grid.shape
    c = grid.cell_m
    c0 = math.floor((x0_m - grid.origin_x_m) / c)
    c1 = math.floor((x1_m - grid.origin_x_m) / c)
    r0 = math.floor((y0_m - grid.origin_y_m) / c)
    r1 = math.floor((y1_m - grid.origin_y_m) / c)
    if c0 >= 0 and r0 >= 0 and c1 < w and r1 < h:
        return grid
    extra = int(math.ceil(step_m / c))
    left = -c0 + extra if c0 < 0 else 0
    right = c1 - (w - 1) + extra if c1 >= w else 0
    below = -r0 + extra if r0 < 0 else 0
    above = r1 - (h - 1) + extra if r1 >= h else 0
    pad = ((below, above), (left, right))
    opaque = None if grid.opaque is None else readonly(np.pad(grid.opaque, pad))
    return VisibilityGrid(seen=readonly(np.pad(grid.seen, pad)), occ=readonly(np.pad(grid.occ, pad)),
                          origin_x_m=grid.origin_x_m - left * c, origin_y_m=grid.origin_y_m - below * c, cell_m=c,
                          scans=grid.scans, opaque=opaque, occupied_count=grid.occupied_count)


def integrate_observation(grid: VisibilityGrid | None, obs: Observation, x_m: float, y_m: float, yaw_rad: float,
                          config: BeliefConfig) -> VisibilityGrid | None:
    """The grid after the observation's lidar sweep at the believed pose (unchanged without a sweep).

    Args:
        grid: The grid before, None if no sweep was integrated yet (then one is centred here). A
            grid the sweep would reach beyond grows first (``grown_to_cover``).
        obs: The observation (``scan`` may be None).
        x_m: Believed x of the robot, metres.
        y_m: Believed y, metres.
        yaw_rad: Believed heading of the robot, radians.
        config: ``visibility_*``.
    """
    scan = obs.scan
    if not config.visibility_enabled or scan is None:
        return grid
    if grid is None:
        grid = VisibilityGrid.empty(x_m, y_m, extent_m=config.visibility_extent_m, cell_m=config.visibility_cell_m)
    reach = scan.range_max_m + grid.cell_m
    grid = grown_to_cover(grid, x_m - reach, y_m - reach, x_m + reach, y_m + reach,
                          step_m=config.visibility_extent_m / 4.0)
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)
    angles = scan_angles(scan)
    return integrate_scan(grid, ranges, angles, x_m=x_m, y_m=y_m, yaw_rad=yaw_rad, range_min_m=scan.range_min_m,
                          range_max_m=scan.range_max_m)
