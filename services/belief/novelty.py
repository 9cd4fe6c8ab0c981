"""Expected novelty: how much unseen area the lidar would reveal from each place (the planner's information gain).

Pure: no I/O. For the lidar, the prediction that matters for exploration is *how much of what a
place shows is still unknown*. Expected novelty of a place (m²): the unknown area a 360-degree lidar
at the place would see within ``range_m``, by ray casting over the visibility grid with unknown cells
treated as transparent and occupied cells (dilated by one cell, so that the gaps between far beams
do not look like windows) as opaque:

    novelty(x) = sum_rays sum_samples [visible and not seen] * r * dtheta * dr

a polar integral (``r dtheta dr`` is the area a sample stands for), so cells crossed by several rays
are not counted twice. The samples sit at ``r = (s + 1/2) dr``, so the sum is an integer times
``dtheta dr^2 / 2`` (``raycast.novelty_weights``, compiled, each ray stopping at its first wall).
A place inside a seen room reveals ~0; one at the door of an unseen room
reveals about that room's area. What a ray sees after it slipped between occupied cells closer
than a door is wide (through a cell of ``screen_mask``) counts ``novelty_gap_weight``: such a gap
is more often the sparse hits of a face the beams grazed than an opening, and behind a face lies
unknown space no look will ever show. ``estimate_novelty`` re-estimates a bounded set of places per
step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from schemas.perception import Observation
from services.belief.config import BeliefConfig
from services.belief.graph import BoolArray, FloatArray, PlaceMap, readonly
from services.belief.raycast import novelty_weights, screened_weights
from services.belief.visibility import VisibilityGrid, dilate_occupied, opaque_cells


@dataclass(frozen=True, slots=True)
class RayFan:
    """Precomputed sample offsets of the novelty ray casting.

    Attributes:
        dx: Shape (rays, samples), metres.
        dy: Shape (rays, samples), metres.
        area: Shape (samples,), m² each sample stands for (``r dtheta dr``).
        opaque_from: Samples before this index never block (the place's own neighbourhood).
        unit_m2: ``dtheta dr^2 / 2``: sample ``s`` stands for ``(2 s + 1)`` of these.
    """

    dx: FloatArray
    dy: FloatArray
    area: FloatArray
    opaque_from: int
    unit_m2: float


def ray_fan(range_m: float, *, rays: int, step_m: float, clear_m: float = 0.1) -> RayFan:
    """The ray fan for novelty: ``rays`` directions, samples every ``step_m`` up to ``range_m``.

    Samples nearer than ``clear_m`` never block (the place's own cell). It must stay below the
    robot's clearance from walls: a place 0.25 m from a wall whose rays ignored their first 0.35 m
    looked through the wall and promised the unknown outside the building.
    """
    theta = (np.arange(rays) + 0.5) * 2.0 * math.pi / rays
    radii = (np.arange(int(math.floor(range_m / step_m))) + 0.5) * step_m
    area = radii * (2.0 * math.pi / rays) * step_m
    dx = np.outer(np.cos(theta), radii)
    dy = np.outer(np.sin(theta), radii)
    return RayFan(readonly(dx), readonly(dy), readonly(area), int(np.searchsorted(radii, clear_m)),
                  (2.0 * math.pi / rays) * step_m * step_m / 2.0)


OPAQUE_RADIUS_M = 0.15
"""Occupied cells stop a novelty ray within this distance, metres (``opaque_mask``)."""


SCREEN_RADIUS_M = 0.25
"""Cells within this of an occupied cell screen a novelty ray (``screen_mask``, ``BeliefConfig.novelty_gap_weight``).

Twice it, 0.5 m, is narrower than any door the robot passes (0.8 m) and wider than the gaps
between the hits of a surface seen at a grazing angle (beams 0.1 m apart at 6 m, 0.3 m apart on
a face seen at 20 degrees), where a ray with the 0.15 m disc alone slips into the unknown space
behind the face: inside a piece of furniture or outside the building, never to be seen.
"""


def screen_mask(grid: VisibilityGrid) -> BoolArray:
    """Cells that screen a novelty ray: occupied cells dilated by a disc of ``SCREEN_RADIUS_M``."""
    return dilate_disc(grid.occ > 0, grid.cell_m, radius_m=SCREEN_RADIUS_M)


def opaque_mask(grid: VisibilityGrid, *, radius_m: float = OPAQUE_RADIUS_M) -> BoolArray:
    """Cells that stop a novelty ray: occupied cells dilated by a disc of ``radius_m`` (at least one cell).

    A wall seen from afar is a row of hit cells with gaps between the beams (360 beams are 0.1 m
    apart at 6 m): the dilation closes gaps up to twice the radius, so rays do not see "unknown
    space" through a wall the lidar itself cannot see through. Up to a cell and a half it is the
    grid's own 3 x 3 dilation (``VisibilityGrid.opaque``, kept up to date incrementally).
    """
    if opaque_reach(grid.cell_m, radius_m=radius_m) <= 1:
        return opaque_cells(grid)
    return dilate_disc(grid.occ > 0, grid.cell_m, radius_m=radius_m)


def opaque_reach(cell_m: float, *, radius_m: float = OPAQUE_RADIUS_M) -> int:
    """The half side, in cells, of the disc ``opaque_mask`` dilates by (its 3 x 3 square below 2)."""
    return max(1, int(math.ceil(radius_m / cell_m - 1e-9)))


def dilate_disc(occupied: BoolArray, cell_m: float, *, radius_m: float = OPAQUE_RADIUS_M) -> BoolArray:
    """``occupied`` dilated by the disc of ``opaque_mask`` (nothing beyond the border).

    A cell's value depends on no cell farther than ``opaque_reach`` cells (each axis).
    """
    k = int(math.ceil(radius_m / cell_m - 1e-9))
    if k <= 1:
        return dilate_occupied(occupied)
    if not occupied.any():
        return occupied
    yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
    disc = ((xx * xx + yy * yy) <= (radius_m / cell_m) ** 2 + 1e-9).astype(np.uint8)
    return cv2.dilate(occupied.astype(np.uint8), disc, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)


def expected_novelty(grid: VisibilityGrid, xy: FloatArray, fan: RayFan, *, opaque: BoolArray | None = None,
                     gap_weight: float = 1.0, screen: BoolArray | None = None) -> FloatArray:
    """Unknown area (m²) visible from each point, unknown cells transparent, occupied ones opaque.

    What a ray sees after it crossed a screen cell (``screen_mask``: it slipped through a gap
    narrower than a door) counts ``gap_weight``: the expectation over "the gap is an opening"
    (``gap_weight``) and "it is a surface the lidar hit too sparsely" (the rest).

    Args:
        grid: The visibility grid.
        xy: Points, shape (P, 2), believed frame, metres.
        fan: The ray fan (range, angular and radial resolution).
        opaque: ``opaque_mask(grid)`` if already computed.
        gap_weight: In [0, 1]; 1 counts what lies beyond a screen fully (no screen is needed).
        screen: ``screen_mask(grid)`` if already computed.

    Returns:
        Shape (P,), m², non-negative; samples outside the grid count as unknown but nothing beyond
        an opaque cell does.

    Examples:
        >>> g = VisibilityGrid.empty(0.0, 0.0, extent_m=10.0, cell_m=0.2)
        >>> fan = ray_fan(2.0, rays=64, step_m=0.1)
        >>> round(float(expected_novelty(g, np.zeros((1, 2)), fan)[0]), 1)  # a disc of radius 2 m
        12.6
    """
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros(0)
    if opaque is None:
        opaque = opaque_mask(grid)
    if gap_weight >= 1.0:
        weights = novelty_weights(pts, fan.dx, fan.dy, fan.opaque_from, seen=grid.seen, opaque=opaque,
                                  origin_x_m=grid.origin_x_m, origin_y_m=grid.origin_y_m, cell_m=grid.cell_m)
        return weights.astype(np.float64) * fan.unit_m2
    if screen is None:
        screen = screen_mask(grid)
    total, open_ = screened_weights(pts, fan.dx, fan.dy, fan.opaque_from, seen=grid.seen, opaque=opaque,
                                    screen=screen, origin_x_m=grid.origin_x_m, origin_y_m=grid.origin_y_m,
                                    cell_m=grid.cell_m)
    return (gap_weight * total + (1.0 - gap_weight) * open_).astype(np.float64) * fan.unit_m2


def estimate_novelty(grid: VisibilityGrid | None, novelty: FloatArray | None, places: PlaceMap, obs: Observation,
                     place_x_m: float, place_y_m: float, config: BeliefConfig, *,
                     floors: dict[int, float] | None = None, opaque: BoolArray | None = None,
                     screen: BoolArray | None = None) -> tuple[FloatArray | None, tuple[int, ...]]:
    """Re-estimate some places' expected novelty after a sweep (nothing without one).

    Only a bounded set of places is re-estimated per step (``novelty_budget``): every place never
    estimated, the places within ``novelty_refresh_radius_m`` of the robot's place, then the places
    with the largest stored novelty (novelty only falls as cells get seen, so a stored value is an
    upper bound and the largest ones are those the planner would chase).

    Args:
        grid: The grid after the sweep.
        novelty: Stored novelty per place (m², NaN = never), or None.
        places: The map after this step.
        obs: The observation (``scan`` may be None: nothing changes).
        place_x_m: x of the place the robot is at, metres.
        place_y_m: y of that place, metres.
        config: Model parameters.
        floors: Place id -> least novelty, m² (the frontier places of ``link_frontiers``: a sight
            line through a slit the dilated ray casting cannot pass still promises that much).
        opaque: ``opaque_mask(grid)`` if already computed (``gridstate.GridState.opaque``).
        screen: ``screen_mask(grid)`` if already computed (``gridstate.GridState.screen``).

    Returns:
        ``(novelty, changed)``: per-place novelty (shape (N,)) and the ids of the places whose
        novelty changed by more than ``novelty_publish_delta_m2`` (or was new).
    """
    scan = obs.scan
    if not config.visibility_enabled or scan is None or grid is None:
        return novelty, ()
    n = places.place_count
    old = np.full(n, np.nan)
    if novelty is not None:
        old[: min(n, len(novelty))] = novelty[:n]
    fresh = np.flatnonzero(~np.isfinite(old))
    near = np.array(places.near(place_x_m, place_y_m, config.novelty_refresh_radius_m), dtype=np.int64)
    floor_ids = np.array(sorted(floors or {}), dtype=np.int64)
    chosen = np.union1d(np.union1d(fresh, near), floor_ids)
    room = config.novelty_budget - len(chosen)
    if room > 0:
        stored = np.where(np.isfinite(old), old, -1.0)
        stored[chosen] = -1.0
        worth = np.flatnonzero(stored > config.novelty_floor_m2)
        if len(worth) > room:
            worth = worth[np.argsort(-stored[worth], kind="stable")[:room]]
        chosen = np.union1d(chosen, worth)
    range_m = min(config.novelty_range_m, scan.range_max_m)
    fan = ray_fan(range_m, rays=config.novelty_rays, step_m=config.novelty_step_m)
    values = (_place_novelty(grid, places.xy[chosen], fan, range_m, config, opaque, screen) if len(chosen)
              else np.zeros(0))
    if floor_ids.size:
        at = np.searchsorted(chosen, floor_ids)
        values[at] = np.maximum(values[at], [floors[int(i)] for i in floor_ids])  # type: ignore[index]
    new = old.copy()
    new[chosen] = values
    prev = old[chosen]
    moved = ~np.isfinite(prev) | (np.abs(values - np.nan_to_num(prev)) > config.novelty_publish_delta_m2)
    return readonly(new), tuple(int(i) for i in chosen[moved])


def _place_novelty(grid: VisibilityGrid, xy: FloatArray, fan: RayFan, range_m: float, config: BeliefConfig,
                   opaque: BoolArray | None = None, screen: BoolArray | None = None) -> FloatArray:
    """Expected novelty of places (m², shape (P,)): the largest over each place and its probes.

    The probes are ``novelty_probes`` points at ``novelty_reach_m`` around the place (those in a
    seen occupied cell are skipped), cast with a fan of half the rays and twice the radial step.
    """
    if opaque is None:
        opaque = opaque_mask(grid)
    gap = config.novelty_gap_weight
    if gap < 1.0 and screen is None:
        screen = screen_mask(grid)
    values = expected_novelty(grid, xy, fan, opaque=opaque, gap_weight=gap, screen=screen)
    k = config.novelty_probes
    if k == 0 or config.novelty_reach_m <= 0 or len(xy) == 0:
        return values
    theta = 2.0 * math.pi * np.arange(k) / k
    offsets = config.novelty_reach_m * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    probes = (xy[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    rows, cols, inside = grid.cells(probes[:, 0], probes[:, 1])
    ok = ~(inside & opaque[rows, cols])
    coarse = ray_fan(range_m, rays=max(8, config.novelty_rays // 2), step_m=2.0 * config.novelty_step_m)
    probed = np.zeros(len(probes))
    if ok.any():
        probed[ok] = expected_novelty(grid, probes[ok], coarse, opaque=opaque, gap_weight=gap, screen=screen)
    return np.maximum(values, probed.reshape(len(xy), k).max(axis=1))
