"""Deterministic generated worlds: offices, houses and warehouses of a requested free area.

``generate_world(kind, area_m2, seed)`` returns the two bands of a building (ROS map_server
convention of ``worlds/data/SOURCES.md``: the low band 0.05–0.30 m that the robot body and lidar
meet, the tall band 0.05–2.0 m that a camera at 0.25 m sees), five start poses and the object list
that gives each piece of furniture its own look. The same arguments give the same arrays; another
seed gives another building (topology, room sizes, loops and dead ends, furniture), not a scaled copy.

The floor plan comes from ``worlds.floorplans``. Here the plan is fitted to the requested area: the
building's outline is rescaled until the reachable free area (the cells a 0.22 m robot disc covers
while its centre stays in the main free area) is within a few per cent of ``area_m2`` (at most
``AREA_TOLERANCE``). Free pockets closed off from that area (no lidar could see into them) are made
solid; slivers the robot cannot reach but its lidar sees (between chair legs, under a desk behind
its chair) stay free, so the world's ``free_area_m2`` is a little larger than the reachable area.

Pure: no files (``worlds.save.world_files`` gives their bytes, ``cogmap world generate`` writes
them), randomness only from generators seeded with ``(seed, kind)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from schemas.robot import RobotBody
from worlds.canvas import Box, clear_cells, disc_kernel
from worlds.errors import GenerationError
from worlds.floorplans import Plan, Space, plan_sliced
from worlds.furniture import Rng
from worlds.warehouses import plan_warehouse

KINDS = ("office", "house", "warehouse")

AREA_LIMITS_M2 = (20.0, 2000.0)
AREA_TOLERANCE = 0.15
RESOLUTION_M = 0.05
ROBOT_RADIUS_M = RobotBody().radius_m
"""The body the generated worlds must let through (the robot's, ``schemas.robot``)."""
START_CLEARANCE_M = 0.5
START_COUNT = 5
_START_MARGIN_M = 0.05
_START_TALL_CLEARANCE_M = 0.3
_FIT_TOLERANCE = 0.03
_FIT_ROUNDS = 8
_FURNISHED_ROUNDS = 3
# Reachable area of the bare plan per m² of the exterior outline, and the share of it that the
# furniture leaves reachable: first guesses per kind.
_EFFICIENCY = {"office": 0.85, "house": 0.85, "warehouse": 0.95}
_FURNITURE_SHARE = {"office": 0.93, "house": 0.8, "warehouse": 0.93}
_ASPECT = {"office": (1.0, 2.2), "house": (1.0, 1.8), "warehouse": (1.0, 2.5)}

BoolArray = npt.NDArray[np.bool_]
Pose = tuple[float, float, float]


@dataclass(frozen=True)
class GeneratedWorld:
    """One generated world, in the map frame (origin at the image's lower-left corner).

    Attributes:
        name: ``KIND_AREA_sSEED``, e.g. ``office_400_s3``.
        kind: ``office``, ``house`` or ``warehouse``.
        seed: The seed.
        requested_area_m2: The area asked for, m².
        resolution_m: Cell size, metres.
        solid: Low band, shape (rows, cols), True where solid; row 0 is the top (largest y).
        tall_solid: Tall band, same shape; contains ``solid``.
        starts: Five start poses ``(x_m, y_m, yaw_rad)``.
        spaces: Every room, corridor, open area and hall, with its interior box (m).
        objects: One entry per object for ``NAME_objects.json`` (``name``, ``kind``, ``in_band``,
            ``wall``, ``exact``, ``hull`` in metres).
        loops: Connections that close a loop in the plan (ring corridors, second doors, openings).
        reachable_area_m2: Free area a 0.22 m robot disc covers from the main free area, m²: the
            area fitted to ``requested_area_m2``.
    """

    name: str
    kind: str
    seed: int
    requested_area_m2: float
    resolution_m: float
    solid: BoolArray
    tall_solid: BoolArray
    starts: tuple[Pose, ...]
    spaces: tuple[Space, ...]
    objects: tuple[dict[str, Any], ...]
    loops: int
    reachable_area_m2: float

    @property
    def free_area_m2(self) -> float:
        """Free area of the low band (the reachable area plus slivers the lidar sees), m²."""
        return float(np.count_nonzero(~self.solid)) * self.resolution_m**2

    @property
    def size_m(self) -> tuple[float, float]:
        """Image ``(width, height)``, metres."""
        return (self.solid.shape[1] * self.resolution_m, self.solid.shape[0] * self.resolution_m)


def world_name(kind: str, area_m2: float, seed: int) -> str:
    """The name of a generated world: ``office_400_s3`` (the area as written, without a trailing ``.0``)."""
    return f"{kind}_{area_m2:g}_s{seed}"


def check_arguments(kind: str, area_m2: float, seed: int) -> None:
    """Raise ``GenerationError`` (one line naming the bad value) unless the arguments can be generated."""
    if kind not in KINDS:
        raise GenerationError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    lo, hi = AREA_LIMITS_M2
    if not (math.isfinite(area_m2) and lo <= area_m2 <= hi):
        raise GenerationError(f"area must be between {lo:g} and {hi:g} m², got {area_m2:g}")
    if seed < 0:
        raise GenerationError(f"seed must be >= 0, got {seed}")


def reachable(solid: npt.NDArray[Any], radius_m: float, *, resolution_m: float) -> tuple[BoolArray, BoolArray]:
    """The main free area of a disc robot: where its centre can go, and the cells it covers.

    Args:
        solid: Solid mask (non-zero = solid), shape (rows, cols).
        radius_m: Robot radius, metres.
        resolution_m: Cell size, metres.

    Returns:
        ``(centres, covered)``: the largest 8-connected set of cells where the disc fits, and every
        cell within ``radius_m`` of one of them; both shape (rows, cols).
    """
    fits = clear_cells(solid, radius_m, resolution_m=resolution_m)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(fits.astype(np.uint8), connectivity=8)
    if count <= 1:
        empty = np.zeros(fits.shape, bool)
        return empty, empty
    main = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    centres = labels == main
    # Cells whose centre is within radius_m of a centre cell's centre: a dilation by a disc.
    near = cv2.dilate(centres.astype(np.uint8), disc_kernel(radius_m / resolution_m + 1e-6)) > 0
    covered = near & (np.asarray(solid) == 0)
    return centres, covered


def _close_pockets(solid: BoolArray, covered: BoolArray) -> BoolArray:
    """``solid`` with every free 4-connected piece that holds no covered cell made solid."""
    count, found = cv2.connectedComponents((~solid).astype(np.uint8), connectivity=4)
    labels = np.asarray(found, np.int64)
    keep = np.zeros(count, bool)
    keep[np.unique(labels[covered])] = True
    keep[0] = False
    return ~keep[labels]


def _kind_index(kind: str) -> int:
    return KINDS.index(kind)


def _rng(seed: int, kind: str, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, _kind_index(kind), stream])


def plan_building(kind: str, width_m: float, height_m: float, *, structure_rng: Rng, furniture_rng: Rng,
                  resolution_m: float = RESOLUTION_M, furnish: bool = True) -> Plan:
    """Lay out and draw one building of ``kind`` (``office``, ``house`` or ``warehouse``).

    Args:
        kind: One of ``KINDS``.
        width_m: Exterior walls' centre-line extent along x, m.
        height_m: The same along y, m.
        structure_rng: Random generator of the walls, corridors, doors, racks.
        furniture_rng: Random generator of the furniture and clutter.
        resolution_m: Cell size, metres.
        furnish: Place furniture and clutter (without, the same structure is drawn bare and fast).

    Returns:
        The plan; the canvas has a ``worlds.floorplans.MARGIN_M`` solid border around the building.

    Raises:
        GenerationError: ``kind`` is not one of ``KINDS``.
    """
    if kind == "warehouse":
        return plan_warehouse(width_m, height_m, structure_rng=structure_rng, furniture_rng=furniture_rng,
                              resolution_m=resolution_m, furnish=furnish)
    if kind in ("office", "house"):
        return plan_sliced(kind, width_m, height_m, structure_rng=structure_rng, furniture_rng=furniture_rng,
                           resolution_m=resolution_m, furnish=furnish)
    raise GenerationError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")


def _plan_for(kind: str, seed: int, width_m: float, height_m: float, *, furnish: bool = True) -> Plan:
    return plan_building(kind, width_m, height_m, structure_rng=_rng(seed, kind, 1),
                         furniture_rng=_rng(seed, kind, 2), resolution_m=RESOLUTION_M, furnish=furnish)


def _fit_bare(kind: str, seed: int, width_m: float, height_m: float, target_m2: float) -> tuple[float, float, float]:
    """Rescale the outline until the bare structure's reachable area is nearest ``target_m2``.

    Returns:
        ``(width_m, height_m, reachable_m2)`` of the best outline found.
    """
    best = (math.inf, width_m, height_m, 0.0)
    for _ in range(_FIT_ROUNDS):
        plan = _plan_for(kind, seed, width_m, height_m, furnish=False)
        _, covered = reachable(plan.canvas.low, ROBOT_RADIUS_M, resolution_m=RESOLUTION_M)
        achieved = float(np.count_nonzero(covered)) * RESOLUTION_M**2
        error = achieved / target_m2 - 1.0 if achieved > 0 else math.inf
        if abs(error) < abs(best[0]):
            best = (error, width_m, height_m, achieved)
        if abs(error) <= _FIT_TOLERANCE / 2 or achieved <= 0:
            break
        scale = math.sqrt(target_m2 / achieved)
        width_m, height_m = width_m * scale, height_m * scale
    return best[1], best[2], best[3]


def _choose_starts(free: BoolArray, tall_free: BoolArray, centres: BoolArray,
                   rng: np.random.Generator) -> tuple[Pose, ...]:
    """Five start poses in the main free area, >= 0.5 m from obstacles (both distance measures), spread apart.

    A start also keeps ``_START_TALL_CLEARANCE_M`` from the tall band, so that no robot starts under a
    rack or a table, with its cameras inside it.
    """
    res = RESOLUTION_M
    need = START_CLEARANCE_M + _START_MARGIN_M
    precise = clear_cells(~free, need, resolution_m=res)
    # The loader's clearance (worlds.maps.world_from_grid) uses OpenCV's 5x5 mask from cell centres.
    loose = cv2.distanceTransform(np.pad(free.astype(np.uint8), 1), cv2.DIST_L2, 5)[1:-1, 1:-1] * res >= need
    above = clear_cells(~tall_free, _START_TALL_CLEARANCE_M, resolution_m=res)
    rows, cols = np.nonzero(centres & precise & loose & above)
    if rows.size < START_COUNT:
        raise GenerationError(f"only {rows.size} cells have {need:.2f} m clearance for the start poses")
    if rows.size > 4000:
        keep = np.sort(rng.choice(rows.size, size=4000, replace=False))
        rows, cols = rows[keep], cols[keep]
    points = np.stack([rows, cols], axis=1).astype(np.float64)
    chosen = [int(rng.integers(rows.size))]
    nearest = np.hypot(*(points - points[chosen[0]]).T)
    for _ in range(START_COUNT - 1):
        best = int(np.argmax(nearest))
        chosen.append(best)
        nearest = np.minimum(nearest, np.hypot(*(points - points[best]).T))
    height = free.shape[0]
    starts = []
    for k in chosen:
        r, c = int(rows[k]), int(cols[k])
        x = round((c + 0.5) * res, 2) + 0.0
        y = round((height - r - 0.5) * res, 2) + 0.0
        starts.append((x, y, round(float(rng.uniform(-math.pi, math.pi)), 2) + 0.0))
    return tuple(starts)


def _objects(plan: Plan) -> tuple[dict[str, Any], ...]:
    out = []
    counts: dict[str, int] = {}
    for piece in plan.pieces:
        counts[piece.kind] = counts.get(piece.kind, 0) + 1
        b = piece.footprint
        hull = [[round(b.x0, 3), round(b.y0, 3)], [round(b.x1, 3), round(b.y0, 3)],
                [round(b.x1, 3), round(b.y1, 3)], [round(b.x0, 3), round(b.y1, 3)]]
        out.append({"name": f"{piece.kind} {counts[piece.kind]}", "kind": piece.kind, "in_band": True,
                    "wall": False, "exact": True, "hull": hull})
    return tuple(out)


def generate_world(kind: str, area_m2: float, seed: int) -> GeneratedWorld:
    """Generate one building of ``kind`` with about ``area_m2`` of robot-reachable free floor.

    Args:
        kind: ``office``, ``house`` or ``warehouse``.
        area_m2: Requested free area of the low band, m² (20 to 2,000).
        seed: Non-negative seed; with ``kind`` and ``area_m2`` it fixes the world.

    Returns:
        The world; its free area is within ``AREA_TOLERANCE`` of ``area_m2``.

    Raises:
        GenerationError: bad arguments, or no layout came within the tolerance.

    Examples:
        >>> w = generate_world("house", 30, seed=1)
        >>> w.name, len(w.starts), abs(w.reachable_area_m2 / 30 - 1) <= AREA_TOLERANCE
        ('house_30_s1', 5, True)
    """
    check_arguments(kind, area_m2, seed)
    shape_rng = _rng(seed, kind, 0)
    aspect = float(shape_rng.uniform(*_ASPECT[kind]))
    if shape_rng.random() < 0.5:
        aspect = 1.0 / aspect
    gross = area_m2 / _EFFICIENCY[kind]
    width, height = math.sqrt(gross * aspect), math.sqrt(gross / aspect)
    # Fit the bare structure (fast) to the area the furniture will leave, then furnish; correct the
    # furniture's share from what it really took and refit when the furnished plan misses.
    share = _FURNITURE_SHARE[kind]
    best: tuple[float, Plan, BoolArray, BoolArray] | None = None
    for _ in range(_FURNISHED_ROUNDS):
        width, height, bare_m2 = _fit_bare(kind, seed, width, height, area_m2 / share)
        plan = _plan_for(kind, seed, width, height)
        centres, covered = reachable(plan.canvas.low, ROBOT_RADIUS_M, resolution_m=RESOLUTION_M)
        achieved = float(np.count_nonzero(covered)) * RESOLUTION_M**2
        error = achieved / area_m2 - 1.0 if achieved > 0 else math.inf
        if best is None or abs(error) < abs(best[0]):
            best = (error, plan, centres, covered)
        if abs(error) <= _FIT_TOLERANCE or achieved <= 0 or bare_m2 <= 0:
            break
        share = achieved / bare_m2
    assert best is not None
    error, plan, centres, covered = best
    if abs(error) > AREA_TOLERANCE:
        raise GenerationError(f"no {kind} layout for seed {seed} came within {AREA_TOLERANCE:.0%} of {area_m2:g} m² "
                              f"(best {error:+.0%})")
    solid = _close_pockets(plan.canvas.low > 0, covered)
    tall = (plan.canvas.tall > 0) | solid
    reachable_m2 = float(np.count_nonzero(covered)) * RESOLUTION_M**2
    starts = _choose_starts(~solid, ~tall, centres, _rng(seed, kind, 3))
    for arr in (solid, tall):
        arr.setflags(write=False)
    return GeneratedWorld(name=world_name(kind, area_m2, seed), kind=kind, seed=seed, requested_area_m2=area_m2,
                          resolution_m=RESOLUTION_M, solid=solid, tall_solid=tall, starts=starts,
                          spaces=tuple(plan.spaces), objects=_objects(plan), loops=plan.loops,
                          reachable_area_m2=reachable_m2)


__all__ = ["AREA_LIMITS_M2", "AREA_TOLERANCE", "KINDS", "Box", "GeneratedWorld", "Space", "check_arguments",
           "generate_world", "reachable", "world_name"]
