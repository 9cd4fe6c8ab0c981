"""Where the lidar says the robot is: kidnap detection and global re-localisation against the visibility grid.

Pure: no I/O, no clock, no logging. The lidar is the strongest evidence of a kidnapping: after a
teleport the sweep stops matching the grid where the belief thinks the robot is. Two tests on the
grid's occupied cells (``VisibilityGrid.occ > 0``), each scoring the sweep's end points by whether
they fall on or next to (one cell) an occupied cell:

- ``scan_fit``: at the believed pose, give or take the scan matcher's small window (drift), the
  share of the end points that land in seen cells and fit. For the kidnap test the fit is strict
  (the end point on an occupied cell itself: furniture legs make "next to one" true almost
  anywhere in an office): a localised belief whose sweep fits less than ``kidnap_fit_threshold``
  of ``kidnap_min_points`` or more such points is lost. Measured on mapped warehouse_large and a
  generated office, with up to 0.1 m and 0.03 rad of drift: true poses fit at least 0.78 (1st
  percentile), poses 2-6 m off at any heading below 0.65 in 95 % of the cases (the dilated fit at
  0.85: 88 % in the office). A fan sees fewer directions: with the ``forward`` rig's 270-degree
  lidar on warehouse_large (two runs, 142 localised steps), true poses fit at least 0.69 (1st
  percentile; one fell to 0.63 and was taken for a kidnapping, then re-localised 8.9 m off), poses
  2-6 m off below 0.55 in 97 % of the cases, so a fan is held to ``kidnap_fan_fit_threshold`` (0.55).
- ``global_match``: every point of a ``relocalise_lattice_m`` lattice over the seen free cells at
  every heading (a coarse pass over ``relocalise_headings`` headings and ``relocalise_beams``
  beams), then the best few refined over ``relocalise_shift_m`` and a heading step with every
  other beam. A pose is proposed when its fit reaches
  ``relocalise_fit`` over at least 70 % of the sweep and no pose farther than ``relocalise_distinct_m``
  comes within ``relocalise_margin`` of it (two look-alike aisles propose nothing: the robot moves
  and looks again).

A proposal is not yet a re-localisation: the belief moves its pose there but stays lost for that
step, and the next observation confirms it (the sweep fits at the proposal moved by odometry) or
not (``core``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from schemas.geometry import wrap_angle
from schemas.simulator import LaserScan
from services.belief.config import BeliefConfig
from services.belief.visibility import VisibilityGrid, block_max, scan_angles

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class Fit:
    """How a sweep fits the grid at a pose.

    Attributes:
        x_m: Pose x (believed frame), metres.
        y_m: Pose y, metres.
        yaw_rad: Heading, radians.
        fit: Share of the end points in seen cells that fall on or next to an occupied cell.
        seen: Share of the end points that fall in seen cells.
        points: End points in seen cells.
        fan: The sweep covers less than a full turn (a lidar's field of view).
    """

    x_m: float
    y_m: float
    yaw_rad: float
    fit: float
    seen: float
    points: int
    fan: bool = False


def _endpoints(scan: LaserScan, stride: int) -> tuple[FloatArray, FloatArray]:
    """Ranges and robot-frame angles of the beams with a return, every ``stride``-th beam."""
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)[::stride]
    angles = scan_angles(scan)[::stride]
    ok = np.isfinite(ranges) & (ranges > max(scan.range_min_m, 0.05)) & (ranges < scan.range_max_m - 1e-6)
    return ranges[ok], angles[ok]


FIT_CELL_M = 0.2
"""The fits are scored on cells of at least this side (a finer grid is max-pooled to it): the
thresholds were measured at 0.2 m, and a strict fit on 0.05 m cells fails true poses whose end points
land a cell off after the scan matcher's 0.1 m steps."""


CoarseBlocks = tuple[BoolArray, BoolArray, "tuple[int, int, int, int] | None"]
"""Of a whole grid: ``block_max(seen, f)``, ``block_max(occ > 0, f)`` and the box of the seen cells."""


def coarsened(grid: VisibilityGrid, cell_m: float, *, blocks: CoarseBlocks | None = None) -> VisibilityGrid:
    """``grid`` on cells of about ``cell_m`` (an integer multiple): seen if any cell was, occupied if any is.

    The window of the seen cells, on the coarse lattice. ``blocks``: the whole grid's coarse cells
    if already computed (``gridstate.GridState.fit_blocks``): the window is cut from them (the
    blocks beyond the last seen row or column hold nothing, as the padding of ``block_max`` does);
    the window's ``occ`` is then 1 where occupied, 0 elsewhere.
    """
    f = int(round(cell_m / grid.cell_m))
    if f <= 1:
        return grid
    if blocks is not None:
        box = blocks[2]
    else:
        rows, cols = np.flatnonzero(grid.seen.any(axis=1)), np.flatnonzero(grid.seen.any(axis=0))
        box = None if rows.size == 0 else (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1)
    if box is None:
        return VisibilityGrid(seen=np.zeros((1, 1), dtype=bool), occ=np.zeros((1, 1), dtype=np.int8),
                              origin_x_m=grid.origin_x_m, origin_y_m=grid.origin_y_m, cell_m=grid.cell_m * f,
                              scans=grid.scans)
    r0, c0 = (box[0] // f) * f, (box[2] // f) * f  # the seen window, on the coarse lattice
    r1, c1 = box[1], box[3]
    if blocks is not None:
        window = (slice(r0 // f, -(-r1 // f)), slice(c0 // f, -(-c1 // f)))
        seen, occ = blocks[0][window], blocks[1][window].astype(np.int8)
    else:
        window = (slice(r0, r1), slice(c0, c1))
        seen, occ = block_max(grid.seen[window], f), block_max(grid.occ[window], f)
    return VisibilityGrid(seen=np.asarray(seen, dtype=bool), occ=np.asarray(occ, dtype=np.int8),
                          origin_x_m=grid.origin_x_m + c0 * grid.cell_m, origin_y_m=grid.origin_y_m + r0 * grid.cell_m,
                          cell_m=grid.cell_m * f, scans=grid.scans)


class GridFit:
    """The grid's fit maps, computed once per grid: occupied-or-next-to-it and seen (on ``FIT_CELL_M`` cells).

    ``near`` (the dilation over the whole seen window) is made when first asked for: a localised
    step only scores the strict fit, on the occupied cells (2.4 ms a step at 10,000 places).
    """

    def __init__(self, grid: VisibilityGrid, *, blocks: CoarseBlocks | None = None):
        grid = coarsened(grid, FIT_CELL_M, blocks=blocks)
        self.grid = grid
        occupied = grid.occ > 0
        self.occupied: BoolArray = np.asarray(occupied, dtype=bool)
        self.seen: BoolArray = np.asarray(grid.seen, dtype=bool)
        self.occupied_cells = int(np.count_nonzero(occupied))

    @cached_property
    def near(self) -> BoolArray:
        """The occupied cells and their eight neighbours."""
        return np.asarray(ndimage.binary_dilation(self.occupied, structure=np.ones((3, 3), dtype=bool)), dtype=bool)

    def free_lattice(self, spacing_m: float) -> FloatArray:
        """Centres of seen cells at least a cell from any occupied one, on a ``spacing_m`` lattice, shape (n, 2)."""
        g = self.grid
        free = self.seen & ~self.near
        stride = max(1, int(round(spacing_m / g.cell_m)))
        rows, cols = np.nonzero(free[::stride, ::stride])
        return np.stack([g.origin_x_m + (cols * stride + 0.5) * g.cell_m,
                         g.origin_y_m + (rows * stride + 0.5) * g.cell_m], axis=1).astype(np.float64)

    def score(self, x: FloatArray, y: FloatArray, *, strict: bool = False) -> tuple[FloatArray, FloatArray]:
        """Per pose (leading axes), the count of end points that fit and that fall in seen cells (last axis summed).

        An end point fits on or next to an occupied cell, or, ``strict``, on one.
        """
        rows, cols, inside = self.grid.cells(x, y)
        seen = self.seen[rows, cols] & inside
        fit = (self.occupied if strict else self.near)[rows, cols] & seen
        return fit.sum(axis=-1).astype(np.float64), seen.sum(axis=-1).astype(np.float64)


def _poses_fit(gf: GridFit, ranges: FloatArray, angles: FloatArray, xs: FloatArray, ys: FloatArray,
               yaws: FloatArray, *, strict: bool = False) -> tuple[FloatArray, FloatArray]:
    """Fit and seen counts of every (x, y, yaw) triple of equal-shape arrays, shape of ``xs``.

    The beams' directions are computed once per distinct heading (a scan fit tries 225 poses at 9
    headings): the same cosines and sines, 25 times fewer.
    """
    headings, which = np.unique(yaws, return_inverse=True)
    which = which.reshape(np.shape(yaws))
    a = headings[:, None] + angles
    ex = xs[..., None] + ranges * np.cos(a)[which]
    ey = ys[..., None] + ranges * np.sin(a)[which]
    return gf.score(ex, ey, strict=strict)


def scan_fit(gf: GridFit, scan: LaserScan, x_m: float, y_m: float, yaw_rad: float, config: BeliefConfig, *,
             strict: bool = False) -> Fit:
    """The best fit of ``scan`` near a pose (within the scan matcher's window ``scan_match_shift_m``, ``_turn_rad``)."""
    ranges, angles = _endpoints(scan, config.scan_match_beam_stride)
    fan = scan.beam_count * scan.angle_increment_rad < 2.0 * math.pi - 1e-6
    if ranges.size == 0:
        return Fit(x_m, y_m, yaw_rad, 0.0, 0.0, 0, fan)
    step = config.scan_match_shift_step_m
    shifts = np.arange(-config.scan_match_shift_m, config.scan_match_shift_m + 1e-9, step)
    turns = np.arange(-config.scan_match_turn_rad, config.scan_match_turn_rad + 1e-9,
                      max(config.scan_match_turn_step_rad, 0.0125))
    dx, dy, dt = np.meshgrid(shifts, shifts, turns, indexing="ij")
    fit, seen = _poses_fit(gf, ranges, angles, x_m + dx.ravel(), y_m + dy.ravel(), yaw_rad + dt.ravel(),
                           strict=strict)
    k = int(np.argmax(fit))
    n = float(ranges.size)
    return Fit(float(x_m + dx.ravel()[k]), float(y_m + dy.ravel()[k]), float(yaw_rad + dt.ravel()[k]),
               float(fit[k] / seen[k]) if seen[k] > 0 else 0.0, float(seen[k] / n), int(seen[k]), fan)


def is_kidnapped(fit: Fit, config: BeliefConfig) -> bool:
    """Whether a localised belief's sweep contradicts the grid: too few of its seen end points fit (a strict fit).

    A fan (a lidar narrower than 360 degrees) is held to ``kidnap_fan_fit_threshold``.
    """
    threshold = config.kidnap_fan_fit_threshold if fit.fan else config.kidnap_fit_threshold
    return fit.points >= config.kidnap_min_points and fit.fit < threshold


COARSE_CHUNK_POSES = 16384
"""Poses ``global_match``'s coarse pass scores at once. All of a 10,000-place map's lattice at once
(27k points, 36 headings, 60 beams: 58 M end points) held 3.6 GB of temporaries; in chunks, the
same fits in about 60 MB."""


def global_match(gf: GridFit, scan: LaserScan, config: BeliefConfig,
                 places_xy: FloatArray | None = None) -> Fit | None:
    """Where in the mapped area the sweep fits unambiguously (see the module docstring), None if nowhere.

    Args:
        gf: The grid's fit maps.
        scan: The sweep.
        config: ``relocalise_*`` parameters.
        places_xy: Candidate positions, shape (n, 2), believed frame (default: the free lattice).
    """
    if places_xy is None:
        places_xy = gf.free_lattice(config.relocalise_lattice_m)
    if len(places_xy) == 0 or gf.occupied_cells < 50:
        return None
    coarse_r, coarse_a = _endpoints(scan, 1)
    if coarse_r.size < config.kidnap_min_points:
        return None
    pick = np.linspace(0, coarse_r.size - 1, min(config.relocalise_beams, coarse_r.size)).astype(np.int64)
    r, a = coarse_r[pick], coarse_a[pick]
    yaws = np.linspace(-math.pi, math.pi, config.relocalise_headings, endpoint=False)
    px, py = places_xy[:, 0], places_xy[:, 1]
    xs = np.broadcast_to(px[:, None], (px.size, yaws.size))
    ys = np.broadcast_to(py[:, None], (px.size, yaws.size))
    ts = np.broadcast_to(yaws[None, :], (px.size, yaws.size))
    rows = max(1, COARSE_CHUNK_POSES // yaws.size)  # lattice points a chunk
    fit = np.concatenate([_poses_fit(gf, r, a, xs[i:i + rows], ys[i:i + rows], ts[i:i + rows])[0]
                          for i in range(0, px.size, rows)])
    order = np.argsort(-fit.ravel())[: config.relocalise_refine]
    refined: list[Fit] = []
    step = 0.1
    shifts = np.arange(-config.relocalise_shift_m, config.relocalise_shift_m + 1e-9, step)
    half = 2.0 * math.pi / config.relocalise_headings
    turns = np.linspace(-half, half, 9)
    dx, dy, dt = (g.ravel() for g in np.meshgrid(shifts, shifts, turns, indexing="ij"))
    fine_r, fine_a = coarse_r[::2], coarse_a[::2]
    n = float(fine_r.size)
    for flat in order.tolist():
        i, j = divmod(flat, yaws.size)
        f, s = _poses_fit(gf, fine_r, fine_a, px[i] + dx, py[i] + dy, yaws[j] + dt)
        k = int(np.argmax(f))
        refined.append(Fit(float(px[i] + dx[k]), float(py[i] + dy[k]), wrap_angle(float(yaws[j] + dt[k])),
                           float(f[k] / s[k]) if s[k] > 0 else 0.0, float(s[k] / n), int(s[k])))
    ranked = sorted(refined, key=lambda c: -(c.fit * c.seen))
    if not ranked:
        return None
    best = ranked[0]
    if best.fit < config.relocalise_fit or best.seen < 0.7:
        return None
    rival = max((c.fit * c.seen for c in ranked[1:]
                 if math.hypot(c.x_m - best.x_m, c.y_m - best.y_m) > config.relocalise_distinct_m), default=0.0)
    if rival > best.fit * best.seen - config.relocalise_margin:
        return None
    return best
