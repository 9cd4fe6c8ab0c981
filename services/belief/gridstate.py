"""What the visibility grid implies, kept between sweeps and recomputed only where a sweep changed it.

Pure: numpy and OpenCV only. ``passage`` (where the body fits), the frontier band of
``frontiers`` (cells within a few steps of unseen space), novelty's opaque disc and the scan
fit's 0.2 m blocks (``relocalise.coarsened``) are *local*: a cell's value depends only on the
grid's seen and occupied cells within a fixed distance of it (the clearance disc; the band's
4-connected steps; the opaque and screen discs; the block). A sweep flips the seen or occupied state of cells
within its range only (``VisibilityGrid.changed``, the box of those cells), so ``derive``
recomputes the whole-grid masks in that box grown by each operation's reach, from the inputs in
the box grown by twice the reach (every cell of the output box then sees all of its inputs), and
keeps the rest: the same masks a computation over the whole grid gives, cell for cell
(``tests/unit/belief/test_gridstate.py`` compares them on recorded and random sweeps). A grid that
grew, a restored one or one of unknown origin is computed whole. The components ``frontier_regions``
labels are not local; on a big grid (``TILED_FROM_CELLS``) they are kept per tile (``tiles``), the
tiles whose passable or band cells changed redone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.belief.frontiers import frontier_band
from services.belief.graph import BoolArray, readonly
from services.belief.novelty import SCREEN_RADIUS_M, dilate_disc, opaque_reach
from services.belief.passage import Passage, clearance_cells, free_cells, passage_margin
from services.belief.relocalise import FIT_CELL_M, CoarseBlocks
from services.belief.tiles import TILE_CELLS, FrontierTiles, build_tiles, update_tiles
from services.belief.visibility import VisibilityGrid, block_max, opaque_cells

Box = tuple[int, int, int, int]
"""``(row0, row1, col0, col1)``, half-open."""

TILED_FROM_CELLS = 2_000_000
"""Grids of at least this many cells keep ``GridState.tiles`` (a 70 m square at 0.05 m).

Measured on the campus (process CPU, a loaded machine): at 10,000 places (5.3 M cells) the flood
fill and labelling of the window took 29 ms a step, the tiles 11 ms with their update; at 1,000
(1.1 M cells, the window half of it) 9 ms against 17 ms: a sweep's boxes then cover most tiles.
"""


@dataclass(frozen=True, slots=True)
class GridState:
    """The full-grid masks derived from one visibility grid (never mutated).

    Attributes:
        seen: The ``seen`` array of the grid they describe (the same object: identifies the grid).
        radius_m: The body radius they were computed for, metres.
        passable: Shape of the grid: ``passage``'s passable cells (False outside its window).
        band: Shape of the grid: the frontier band (``frontiers.frontier_band``) over the whole grid.
        opaque: Shape of the grid: the cells that stop a novelty ray (``novelty.opaque_mask``).
        screen: Shape of the grid: the cells that screen one (``novelty.screen_mask``).
        fit_seen: ``block_max(seen, f)`` of the whole grid on the scan fit's cells
            (``relocalise.FIT_CELL_M``, ``f`` grid cells a side), None when they are the grid's.
        fit_occupied: ``block_max(occ > 0, f)``, likewise.
        seen_box: The box of the seen cells, None when nothing is seen.
        tiles: The components of ``passable`` and of ``passable & band`` per tile
            (``tiles.FrontierTiles``: what ``frontier_regions`` labels), None when not kept.
    """

    seen: BoolArray
    radius_m: float
    passable: BoolArray
    band: BoolArray
    opaque: BoolArray
    screen: BoolArray
    seen_box: Box | None
    fit_seen: BoolArray | None = None
    fit_occupied: BoolArray | None = None
    tiles: FrontierTiles | None = None

    def fit_blocks(self) -> CoarseBlocks | None:
        """The coarse cells ``relocalise.GridFit`` scores on, None when the grid's own cells are."""
        if self.fit_seen is None or self.fit_occupied is None:
            return None
        return self.fit_seen, self.fit_occupied, self.seen_box

    def passage(self, grid: VisibilityGrid) -> Passage:
        """``passage.passage(grid, radius_m=self.radius_m)``: the passable cells over the seen window."""
        if self.seen_box is None:
            return Passage(np.zeros((0, 0), dtype=bool), 0, 0, grid.origin_x_m, grid.origin_y_m, grid.cell_m)
        r0, r1, c0, c1 = _grown(self.seen_box, passage_margin(self.radius_m, grid.cell_m), grid.shape)
        return Passage(self.passable[r0:r1, c0:c1], r0, c0, grid.origin_x_m, grid.origin_y_m, grid.cell_m)


def _grown(box: Box, by: int, shape: tuple[int, int]) -> Box:
    r0, r1, c0, c1 = box
    return max(0, r0 - by), min(shape[0], r1 + by), max(0, c0 - by), min(shape[1], c1 + by)


def seen_box_of(seen: BoolArray) -> Box | None:
    """The box of the seen cells of ``seen`` (None when nothing is seen)."""
    rows = np.flatnonzero(seen.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(seen.any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def band_reach(radius_m: float, cell_m: float) -> int:
    """4-connected steps the frontier band reaches from unseen space (``frontier_regions``: ``2 k + 2``)."""
    return 2 * int(math.ceil(radius_m / cell_m)) + 2


def _band(grid: VisibilityGrid, box: Box, radius_m: float) -> BoolArray:
    r0, r1, c0, c1 = box
    return frontier_band(grid.seen[r0:r1, c0:c1], grid.occ[r0:r1, c0:c1] > 0, opaque_cells(grid)[r0:r1, c0:c1],
                         iterations=band_reach(radius_m, grid.cell_m))


def _opaque(grid: VisibilityGrid, box: Box) -> BoolArray:
    r0, r1, c0, c1 = box
    return dilate_disc(grid.occ[r0:r1, c0:c1] > 0, grid.cell_m)


def _screen(grid: VisibilityGrid, box: Box) -> BoolArray:
    r0, r1, c0, c1 = box
    return dilate_disc(grid.occ[r0:r1, c0:c1] > 0, grid.cell_m, radius_m=SCREEN_RADIUS_M)


def _patch(full: BoolArray, out: Box, inner: Box, values: BoolArray) -> None:
    """``full[out] = values[out - inner]`` (``values`` computed on the box ``inner`` containing ``out``)."""
    r0, r1, c0, c1 = out
    i0, _, j0, _ = inner
    full[r0:r1, c0:c1] = values[r0 - i0:r1 - i0, c0 - j0:c1 - j0]


def derive(state: GridState | None, grid: VisibilityGrid, *, parent: VisibilityGrid | None,
           radius_m: float, tile_cells: int | None = None) -> GridState:
    """The masks of ``grid``, from those of ``parent`` (the grid it was integrated from) where they are known.

    Args:
        state: The masks of ``parent`` (or of ``grid`` itself), None when there are none.
        grid: The grid now.
        parent: The grid ``grid`` was integrated from by one sweep (``visibility.integrate_scan``),
            or None.
        radius_m: The body radius, metres.
        tile_cells: Keep tiles of this side whatever the grid's size (None: tiles of ``TILE_CELLS``
            on a grid of ``TILED_FROM_CELLS`` or more). An update keeps its state's tiles, if any.

    Returns:
        The masks of ``grid``: ``state`` itself if it already describes it; updated in the box the
        sweep changed if it describes ``parent`` and ``grid`` has the same shape and origin; else
        computed over the whole grid.
    """
    if state is not None and state.seen is grid.seen and state.radius_m == radius_m:
        return state
    incremental = (state is not None and parent is not None and state.seen is parent.seen
                   and state.radius_m == radius_m and grid.changed is not None and grid.shape == parent.shape
                   and grid.origin_x_m == parent.origin_x_m and grid.origin_y_m == parent.origin_y_m
                   and grid.cell_m == parent.cell_m)
    if not incremental:
        whole = (0, grid.shape[0], 0, grid.shape[1])
        passable, band = free_cells(grid, whole, radius_m), _band(grid, whole, radius_m)
        return GridState(seen=grid.seen, radius_m=radius_m, passable=passable, band=band, opaque=_opaque(grid, whole),
                         screen=_screen(grid, whole), seen_box=seen_box_of(grid.seen), **_fit_blocks(grid, None, whole),
                         tiles=_tiles(passable, band, tile_cells))
    assert state is not None
    return _update(state, grid, radius_m, passable_reach=clearance_cells(radius_m, grid.cell_m),
                   band_reach=band_reach(radius_m, grid.cell_m), opaque_reach=opaque_reach(grid.cell_m),
                   screen_reach=opaque_reach(grid.cell_m, radius_m=SCREEN_RADIUS_M))


def _update(state: GridState, grid: VisibilityGrid, radius_m: float, *, passable_reach: int, band_reach: int,
            opaque_reach: int, screen_reach: int) -> GridState:
    """``state`` (of the grid before the sweep) updated in the box the sweep changed, grown by each mask's reach.

    A cell is passable from its own state and the occupied cells of the clearance disc around it
    (``passable_reach``: the disc's half side). A cell is in the band when a path of at most
    ``band_reach`` 4-connected steps joins it to an unseen cell, every step onto an allowed cell
    (seen-free or unseen, and not next to an occupied one). A sweep changes the unseen cells inside
    ``grid.changed`` and the allowed ones at most a cell beyond it, so a cell whose band value
    changed lies within ``band_reach`` of the box: on the path, an unseen end inside the box is at
    most ``band_reach`` steps away, an allowed cell beyond it at most ``band_reach - 1``. A cell
    stops a novelty ray when an occupied cell lies in the disc around it (``opaque_reach``: its
    half side), screens one likewise (``screen_reach``). Each value is recomputed from the cells
    within its reach, all inside the inner box.
    """
    assert grid.changed is not None
    changed = grid.changed
    if changed[0] >= changed[1] or changed[2] >= changed[3]:
        return GridState(seen=grid.seen, radius_m=radius_m, passable=state.passable, band=state.band,
                         opaque=state.opaque, screen=state.screen, seen_box=state.seen_box, fit_seen=state.fit_seen,
                         fit_occupied=state.fit_occupied, tiles=state.tiles)
    shape = grid.shape
    passable, band, opaque = state.passable.copy(), state.band.copy(), state.opaque.copy()
    ok_box = _grown(changed, passable_reach, shape)
    inner = _grown(ok_box, passable_reach, shape)
    _patch(passable, ok_box, inner, free_cells(grid, inner, radius_m))
    band_box = _grown(changed, band_reach, shape)
    inner = _grown(band_box, band_reach, shape)
    _patch(band, band_box, inner, _band(grid, inner, radius_m))
    out = _grown(changed, opaque_reach, shape)
    inner = _grown(out, opaque_reach, shape)
    _patch(opaque, out, inner, _opaque(grid, inner))
    screen = state.screen.copy()
    out = _grown(changed, screen_reach, shape)
    inner = _grown(out, screen_reach, shape)
    _patch(screen, out, inner, _screen(grid, inner))
    box = changed if state.seen_box is None else (min(state.seen_box[0], changed[0]),
                                                  max(state.seen_box[1], changed[1]),
                                                  min(state.seen_box[2], changed[2]),
                                                  max(state.seen_box[3], changed[3]))
    for mask in (passable, band, opaque, screen):
        mask.setflags(write=False)
    tiles = (_tiles(passable, band, None) if state.tiles is None
             else update_tiles(state.tiles, passable, band, ok_box=ok_box, band_box=band_box,
                               was=(state.passable, state.band)))
    return GridState(seen=grid.seen, radius_m=radius_m, passable=passable, band=band, opaque=opaque, screen=screen,
                     seen_box=box, **_fit_blocks(grid, state, changed), tiles=tiles)


def _tiles(passable: BoolArray, band: BoolArray, side: int | None) -> FrontierTiles | None:
    """The tiles of a grid computed whole (``derive``'s ``tile_cells``)."""
    if side is None:
        return build_tiles(passable, band, side=TILE_CELLS) if passable.size >= TILED_FROM_CELLS else None
    return build_tiles(passable, band, side=side)


def _fit_blocks(grid: VisibilityGrid, state: GridState | None, changed: Box) -> dict[str, BoolArray | None]:
    """``fit_seen`` and ``fit_occupied`` of ``grid``: those of ``state`` with the blocks ``changed`` touches redone."""
    f = fit_factor(grid.cell_m)
    if f <= 1:
        return {"fit_seen": None, "fit_occupied": None}
    if state is None or state.fit_seen is None or state.fit_occupied is None:
        return {"fit_seen": readonly(block_max(grid.seen, f)), "fit_occupied": readonly(block_max(grid.occ > 0, f))}
    h, w = grid.shape
    b0, b1, a0, a1 = changed[0] // f, -(-changed[1] // f), changed[2] // f, -(-changed[3] // f)
    rows, cols = slice(b0 * f, min(h, b1 * f)), slice(a0 * f, min(w, a1 * f))
    seen, occupied = state.fit_seen.copy(), state.fit_occupied.copy()
    seen[b0:b1, a0:a1] = block_max(grid.seen[rows, cols], f)
    occupied[b0:b1, a0:a1] = block_max(grid.occ[rows, cols] > 0, f)
    return {"fit_seen": readonly(seen), "fit_occupied": readonly(occupied)}


def fit_factor(cell_m: float) -> int:
    """Grid cells per side of the scan fit's cells (``relocalise.coarsened``)."""
    return int(round(FIT_CELL_M / cell_m))
