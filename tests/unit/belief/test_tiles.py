"""The per-tile components (``tiles``) give ``frontier_regions`` the same answer as the whole-window labelling.

On random grids cut into small tiles (so that components cross many tile borders and corners),
changed by random sweeps, and on the real sweeps of an exploration: the tiles an update keeps and
redoes equal tiles built from scratch, and the frontiers found from them (points, sizes, the
reachable cells) are, bit for bit, those of the flood fill and labelling of the window.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from services.belief import core
from services.belief.config import BeliefServiceConfig
from services.belief.frontiers import frontier_regions
from services.belief.gridstate import TILED_FROM_CELLS, GridState, derive
from services.belief.tiles import FrontierTiles, TiledReach, _roots, build_tiles
from services.belief.visibility import VisibilityGrid, dilate_occupied
from tests.unit.belief.recorded import recorded
from tests.unit.belief.test_gridstate import RADIUS_M, random_sweep, same_frontiers


def same_tiles(a: FrontierTiles, b: FrontierTiles) -> list[str]:
    """How two tilings differ (labels, sizes, parents, links), empty when they do not."""
    out: list[str] = []
    for name in ("ok", "band"):
        for t, (x, y) in enumerate(zip(getattr(a, name), getattr(b, name), strict=True)):
            if (x is None) != (y is None):
                out.append(f"{name} tile {t}: one is empty")
                continue
            if x is None or y is None:
                continue
            fields = ("count", "top", "bottom", "left", "right", "dense", "cells", "labels", "sizes", "parent")
            for f in fields:
                u, v = getattr(x, f), getattr(y, f)
                if (u is None) != (v is None) or (u is not None and not np.array_equal(u, v)):
                    out.append(f"{name} tile {t}: {f}")
        for k, (x, y) in enumerate(zip(getattr(a, f"{name}_links"), getattr(b, f"{name}_links"), strict=True)):
            if (x is None) != (y is None) or (x is not None and not np.array_equal(x, y)):
                out.append(f"{name} link {k}")
    return out


def frontiers_agree(grid: VisibilityGrid, state: GridState, x: float, y: float) -> int:
    """Assert the tiled and the whole-window frontiers agree at ``(x, y)``; the clusters found."""
    p = state.passage(grid)
    for most in (None, 1, 3):
        for min_cells in (1, 3, 12):
            ref = frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=min_cells, passable=p,
                                   band=state.band, most=most)
            got = frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=min_cells, passable=p,
                                   band=state.band, most=most, tiles=state.tiles)
            assert same_frontiers(got, ref), (most, min_cells)
    return len(ref.points)


def random_room(rng: np.random.Generator, shape: tuple[int, int]) -> VisibilityGrid:
    """Seen rectangles with wall cells and specks: passable regions of many shapes, some cut off."""
    h, w = shape
    seen = np.zeros(shape, dtype=bool)
    for _ in range(int(rng.integers(3, 12))):
        r, c = int(rng.integers(0, h - 10)), int(rng.integers(0, w - 10))
        seen[r:r + int(rng.integers(8, 60)), c:c + int(rng.integers(8, 60))] = True
    occ = np.where(seen, -1, 0).astype(np.int8)
    occ[seen & (rng.random(shape) < 0.01)] = 2
    walls = rng.integers(0, min(h, w), 3)
    occ[walls[0], :][seen[walls[0], :]] = 2
    occ[:, walls[1]][seen[:, walls[1]]] = 2
    return VisibilityGrid(seen=seen, occ=occ, origin_x_m=-1.0, origin_y_m=2.0, cell_m=0.05,
                          opaque=dilate_occupied(occ > 0))


@pytest.mark.parametrize("seed", range(8))
def test_tiled_frontiers_are_the_labelled_window_on_random_grids(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    grid = random_room(rng, (int(rng.integers(40, 140)), int(rng.integers(40, 140))))
    side = int(rng.choice([5, 16, 33]))
    state = derive(None, grid, parent=None, radius_m=RADIUS_M, tile_cells=side)
    assert state.tiles is not None and state.tiles.side == side
    cells = np.argwhere(state.passable)
    clusters = 0
    for r, c in cells[rng.choice(len(cells), size=min(6, len(cells)), replace=False)]:
        clusters += frontiers_agree(grid, state, grid.origin_x_m + (c + 0.5) * 0.05, grid.origin_y_m + (r + 0.5) * 0.05)
    assert clusters > 0


@pytest.mark.parametrize("seed", range(4))
def test_updated_tiles_are_the_tiles_built_whole(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = random_room(rng, (90, 110))
    state = derive(None, grid, parent=None, radius_m=RADIUS_M, tile_cells=16)
    clusters = 0
    for _ in range(40):
        nxt = random_sweep(grid, rng)
        state = derive(state, nxt, parent=grid, radius_m=RADIUS_M)
        grid = nxt
        assert state.tiles is not None
        assert same_tiles(state.tiles, build_tiles(state.passable, state.band, side=16)) == []
        cells = np.argwhere(state.passable)
        if len(cells):
            r, c = cells[rng.integers(len(cells))]
            clusters += frontiers_agree(grid, state, grid.origin_x_m + (c + 0.5) * 0.05,
                                        grid.origin_y_m + (r + 0.5) * 0.05)
    assert clusters > 0


@pytest.mark.timeout(300)
def test_tiled_frontiers_follow_real_sweeps() -> None:
    config = BeliefServiceConfig()
    belief = core.initial_belief(config)
    tiled: GridState | None = None
    clusters = 0
    for obs in recorded(40, "warehouse_small"):
        before = belief
        belief, _ = core.step(belief, obs, config)
        grid = belief.grid
        assert grid is not None
        tiled = derive(tiled, grid, parent=before.grid, radius_m=RADIUS_M, tile_cells=64)
        assert tiled.tiles is not None
        assert same_tiles(tiled.tiles, build_tiles(tiled.passable, tiled.band, side=64)) == []
        clusters += frontiers_agree(grid, tiled, belief.believed_x_m, belief.believed_y_m)
    assert clusters > 40


def test_only_a_big_grid_keeps_tiles() -> None:
    small = VisibilityGrid.empty(0.0, 0.0, extent_m=20.0, cell_m=0.05)
    big = VisibilityGrid.empty(0.0, 0.0, extent_m=72.0, cell_m=0.05)
    assert small.seen.size < TILED_FROM_CELLS <= big.seen.size
    assert derive(None, small, parent=None, radius_m=RADIUS_M).tiles is None
    assert derive(None, big, parent=None, radius_m=RADIUS_M).tiles is not None


@pytest.mark.parametrize("seed", range(5))
def test_roots_name_the_components_of_the_graph(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    m = int(rng.integers(0, 2 * n))
    a, b = rng.integers(0, n, m).astype(np.int64), rng.integers(0, n, m).astype(np.int64)
    roots = _roots(n, a, b)
    _, want = connected_components(coo_matrix((np.ones(m), (a, b)), shape=(n, n)), directed=False)
    assert all(roots[i] <= i for i in range(n))  # the least node of each component
    assert np.array_equal(roots[:, None] == roots[None, :], want[:, None] == want[None, :])


def test_the_tiled_reach_is_indexed_as_the_array_it_stands_for() -> None:
    rng = np.random.default_rng(7)
    grid = random_room(rng, (70, 90))
    state = derive(None, grid, parent=None, radius_m=RADIUS_M, tile_cells=8)
    cells = np.argwhere(state.passable)
    r, c = cells[len(cells) // 2]
    x, y = grid.origin_x_m + (c + 0.5) * 0.05, grid.origin_y_m + (r + 0.5) * 0.05
    p = state.passage(grid)
    ref = frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=3, passable=p, band=state.band)
    got = frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=3, passable=p, band=state.band,
                           tiles=state.tiles)
    assert isinstance(got.reachable, TiledReach) and isinstance(ref.reachable, np.ndarray)
    want = ref.reachable
    assert got.reachable.shape == want.shape
    h, w = want.shape
    for i0, i1, j0, j1 in ((0, h, 0, w), (3, 17, 5, 40), (h - 4, h + 30, -3 + w, w + 9), (10, 10, 0, w)):
        assert np.array_equal(got.reachable[i0:i1, j0:j1], want[i0:i1, j0:j1])
    for i, j in rng.integers(0, (h, w), size=(50, 2)):
        assert got.reachable[int(i), int(j)] == bool(want[i, j])
    with pytest.raises(IndexError):
        got.reachable[h, 0]


def test_a_tile_too_big_for_16_bit_labels_is_refused() -> None:
    with pytest.raises(ValueError, match="tile side"):
        build_tiles(np.ones((4, 4), dtype=bool), np.ones((4, 4), dtype=bool), side=300)
