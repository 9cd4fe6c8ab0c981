"""The grid's derived masks kept between sweeps (``gridstate``) equal a computation over the whole grid.

On the real sweeps of an exploration and on random grids changed by random "sweeps" (cells flipped
in a random box, up to its edges), the masks ``derive`` updates in the changed box must be, cell
for cell, those computed from scratch: the passable cells of ``passage``, the frontier band of
``frontier_band`` and the seen window. A reach one cell short must be caught (the random case
checks that the comparison would fail), and a belief without the masks (a restored one) must go
on exactly as one that kept them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from services.belief import core
from services.belief.config import BeliefConfig, BeliefServiceConfig
from services.belief.frontiers import Frontiers, frontier_band, frontier_regions
from services.belief.gridstate import GridState, _update, band_reach, derive, seen_box_of
from services.belief.novelty import SCREEN_RADIUS_M, opaque_mask, opaque_reach, screen_mask
from services.belief.passage import clearance_cells, free_cells, passage
from services.belief.relocalise import GridFit
from services.belief.visibility import VisibilityGrid, dilate_occupied, opaque_cells
from tests.unit.belief import legacy
from tests.unit.belief.recorded import recorded, same_belief

RADIUS_M = 0.22


def whole(grid: VisibilityGrid, radius_m: float = RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
    """The two masks computed over the whole grid."""
    box = (0, grid.shape[0], 0, grid.shape[1])
    band = frontier_band(grid.seen, grid.occ > 0, opaque_cells(grid), iterations=band_reach(radius_m, grid.cell_m))
    return free_cells(grid, box, radius_m), band


def differences(state: GridState, grid: VisibilityGrid) -> list[str]:
    """How ``state`` differs from the masks of ``grid`` computed from scratch (empty: not at all)."""
    passable, band = whole(grid)
    out = []
    if not np.array_equal(state.passable, passable):
        out.append(f"passable: {int((state.passable != passable).sum())} cells")
    if not np.array_equal(state.band, band):
        out.append(f"band: {int((state.band != band).sum())} cells")
    if not np.array_equal(state.opaque, opaque_mask(grid)):
        out.append(f"opaque: {int((state.opaque != opaque_mask(grid)).sum())} cells")
    if not np.array_equal(state.screen, screen_mask(grid)):
        out.append(f"screen: {int((state.screen != screen_mask(grid)).sum())} cells")
    if grid.occupied_count is not None and grid.occupied_count != int(np.count_nonzero(grid.occ > 0)):
        out.append(f"occupied count {grid.occupied_count}")
    fit, ref = GridFit(grid, blocks=state.fit_blocks()), GridFit(grid)
    if not (np.array_equal(fit.seen, ref.seen) and np.array_equal(fit.occupied, ref.occupied)
            and np.array_equal(fit.near, ref.near) and fit.occupied_cells == ref.occupied_cells
            and (fit.grid.shape, fit.grid.origin_x_m, fit.grid.origin_y_m, fit.grid.cell_m)
            == (ref.grid.shape, ref.grid.origin_x_m, ref.grid.origin_y_m, ref.grid.cell_m)):
        out.append("fit blocks")
    if state.seen_box != seen_box_of(grid.seen):
        out.append(f"seen box {state.seen_box} != {seen_box_of(grid.seen)}")
    p, q = state.passage(grid), passage(grid, radius_m=RADIUS_M)
    if (p.row0, p.col0) != (q.row0, q.col0) or not np.array_equal(p.ok, q.ok):
        out.append("passage window")
    return out


@pytest.mark.timeout(300)
def test_masks_follow_real_sweeps() -> None:
    config = BeliefServiceConfig()
    assert config.body.radius_m == RADIUS_M
    belief = core.initial_belief(config)
    incremental = 0
    for obs in recorded(40, "warehouse_small"):
        before = belief
        belief, _ = core.step(belief, obs, config)
        grid, state = belief.grid, belief.derived
        assert grid is not None and state is not None
        if before.grid is not None and grid is not before.grid and grid.changed is not None \
                and grid.shape == before.grid.shape:
            incremental += 1
        assert differences(state, grid) == [], f"step {obs.step}"
        fr = frontier_regions(grid, belief.believed_x_m, belief.believed_y_m, clearance_m=RADIUS_M, min_cells=3)
        fast = frontier_regions(grid, belief.believed_x_m, belief.believed_y_m, clearance_m=RADIUS_M, min_cells=3,
                                passable=state.passage(grid), band=state.band)
        assert np.array_equal(fr.points, fast.points) and np.array_equal(fr.sizes, fast.sizes)
        assert np.array_equal(fr.reachable, fast.reachable) and (fr.row0, fr.col0) == (fast.row0, fast.col0)
    assert incremental >= 20  # most steps were updates, not computations from scratch


@pytest.mark.timeout(300)
def test_a_belief_without_masks_goes_on_the_same() -> None:
    config = BeliefServiceConfig()
    stream = recorded(40, "warehouse_small")
    kept = dropped = core.initial_belief(config)
    for k, obs in enumerate(stream):
        kept, _ = core.step(kept, obs, config)
        if k % 7 == 3:
            dropped = dataclasses.replace(dropped, derived=None)  # as after a restore
        dropped, _ = core.step(dropped, obs, config)
        assert same_belief(kept, dropped) == [], f"step {obs.step}"
        assert kept.derived is not None and dropped.derived is not None
        assert np.array_equal(kept.derived.passable, dropped.derived.passable)
        assert np.array_equal(kept.derived.band, dropped.derived.band)


def random_sweep(grid: VisibilityGrid, rng: np.random.Generator) -> VisibilityGrid:
    """``grid`` after random flips in a random box: cells seen, occupied or freed, as a sweep would."""
    h, w = grid.shape
    r0, c0 = int(rng.integers(0, h - 2)), int(rng.integers(0, w - 2))
    unseen = np.argwhere(~grid.seen[: h - 2, : w - 2])
    if len(unseen) and rng.random() < 0.5:  # a sweep that sees an unseen cell: a seed of the band goes
        r0, c0 = (int(v) for v in unseen[rng.integers(len(unseen))])
    side = int(rng.choice([3, 30]))  # small boxes put every change at the box's edge
    r1, c1 = int(rng.integers(r0 + 1, min(h, r0 + side) + 1)), int(rng.integers(c0 + 1, min(w, c0 + side) + 1))
    seen, occ = grid.seen.copy(), grid.occ.copy()
    sub = rng.random((r1 - r0, c1 - c0))
    new_seen = sub < 0.6
    seen[r0:r1, c0:c1] |= new_seen
    hits = (sub < 0.08) & seen[r0:r1, c0:c1]
    frees = (sub > 0.3) & (sub < 0.6)
    block = occ[r0:r1, c0:c1]
    block[frees] = np.maximum(block[frees].astype(np.int16) - 3, -6).astype(np.int8)
    block[hits] = np.minimum(block[hits].astype(np.int16) + 2, 6).astype(np.int8)
    flipped = (grid.seen != seen) | ((grid.occ > 0) != (occ > 0))
    rows, cols = np.nonzero(flipped)
    changed = (0, 0, 0, 0) if rows.size == 0 else (int(rows.min()), int(rows.max()) + 1, int(cols.min()),
                                                    int(cols.max()) + 1)
    return VisibilityGrid(seen=seen, occ=occ, origin_x_m=grid.origin_x_m, origin_y_m=grid.origin_y_m,
                          cell_m=grid.cell_m, scans=grid.scans + 1, opaque=dilate_occupied(occ > 0), changed=changed)


@pytest.mark.parametrize("seed", range(6))
def test_masks_follow_random_sweeps(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = VisibilityGrid.empty(0.0, 0.0, extent_m=4.0, cell_m=0.05)  # 80 x 80 cells
    if seed % 2:  # a seen room with a few unseen cells and wall cells: each band cell hangs on a far seed
        seen = rng.random(grid.shape) > 0.004
        occ = np.where(seen & (rng.random(grid.shape) < 0.01), 2, -1).astype(np.int8)
        grid = VisibilityGrid(seen=seen, occ=occ, origin_x_m=grid.origin_x_m, origin_y_m=grid.origin_y_m,
                              cell_m=grid.cell_m, opaque=dilate_occupied(occ > 0))
    state = derive(None, grid, parent=None, radius_m=RADIUS_M)
    caught = {"passable": 0, "band": 0, "opaque": 0, "screen": 0}
    screen = opaque_reach(grid.cell_m, radius_m=SCREEN_RADIUS_M)
    for _ in range(60):
        nxt = random_sweep(grid, rng)
        reach = clearance_cells(RADIUS_M, grid.cell_m), band_reach(RADIUS_M, grid.cell_m)
        for name, short in (("passable", (reach[0] - 1, reach[1], 3, screen)),
                            ("band", (reach[0], reach[1] - 1, 3, screen)), ("opaque", (*reach, 2, screen)),
                            ("screen", (*reach, 3, screen - 1))):
            wrong = _update(state, nxt, RADIUS_M, passable_reach=short[0], band_reach=short[1],
                            opaque_reach=short[2], screen_reach=short[3])
            caught[name] += any(d.startswith(name) for d in differences(wrong, nxt))
        state = derive(state, nxt, parent=grid, radius_m=RADIUS_M)
        assert differences(state, nxt) == []
        grid = nxt
    assert caught["passable"] > 0 and caught["opaque"] > 0 and caught["screen"] > 0  # a reach one cell short
    if seed % 2:
        assert caught["band"] > 0


def test_a_grown_or_foreign_grid_is_computed_whole() -> None:
    config = BeliefConfig()
    grid = VisibilityGrid.empty(0.0, 0.0, extent_m=2.0, cell_m=0.05)
    state = derive(None, grid, parent=None, radius_m=config.body.radius_m)
    assert derive(state, grid, parent=None, radius_m=config.body.radius_m) is state
    seen = grid.seen.copy()
    seen[10:20, 10:20] = True
    other = VisibilityGrid(seen=seen, occ=grid.occ, origin_x_m=0.0, origin_y_m=0.0, cell_m=0.05, changed=(0, 0, 0, 0))
    # ``other`` does not come from ``grid`` by a sweep (its box says nothing changed): not updated from ``state``
    again = derive(state, other, parent=None, radius_m=config.body.radius_m)
    assert differences(again, other) == []


def same_frontiers(a: Frontiers, b: Frontiers) -> bool:
    """Whether two results of ``frontier_regions`` are the same, bit for bit."""
    return (np.array_equal(a.points, b.points) and np.array_equal(a.sizes, b.sizes)
            and np.array_equal(a.reachable, b.reachable) and (a.row0, a.col0) == (b.row0, b.col0))


@pytest.mark.timeout(300)
def test_frontiers_are_those_of_the_labelled_window_on_real_sweeps() -> None:
    config = BeliefServiceConfig()
    belief = core.initial_belief(config)
    clusters = 0
    for obs in recorded(40, "warehouse_small"):
        belief, _ = core.step(belief, obs, config)
        grid, state = belief.grid, belief.derived
        assert grid is not None and state is not None
        x, y = belief.believed_x_m, belief.believed_y_m
        ref = legacy.frontier_regions_labelled(grid, x, y, clearance_m=RADIUS_M, min_cells=3)
        assert same_frontiers(frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=3), ref)
        assert same_frontiers(frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=3,
                                               passable=state.passage(grid), band=state.band), ref)
        few = frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=3, passable=state.passage(grid),
                               band=state.band, most=2)
        assert np.array_equal(few.points, ref.points[:2]) and np.array_equal(few.sizes, ref.sizes[:2])
        clusters += len(ref.points)
    assert clusters > 40


@pytest.mark.parametrize("seed", range(8))
def test_frontiers_are_those_of_the_labelled_window_on_random_grids(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    h, w = (int(v) for v in rng.integers(40, 140, 2))
    seen = np.zeros((h, w), dtype=bool)
    for _ in range(int(rng.integers(3, 12))):  # seen rectangles, some touching, with walls and specks
        r, c = int(rng.integers(0, h - 10)), int(rng.integers(0, w - 10))
        seen[r:r + int(rng.integers(8, 60)), c:c + int(rng.integers(8, 60))] = True
    occ = np.where(seen, -1, 0).astype(np.int8)
    occ[seen & (rng.random((h, w)) < 0.01)] = 2
    walls = rng.integers(0, min(h, w), 3)
    occ[walls[0], :][seen[walls[0], :]] = 2
    occ[:, walls[1]][seen[:, walls[1]]] = 2
    grid = VisibilityGrid(seen=seen, occ=occ, origin_x_m=-1.0, origin_y_m=2.0, cell_m=0.05,
                          opaque=dilate_occupied(occ > 0))
    state = derive(None, grid, parent=None, radius_m=RADIUS_M)
    cells = np.argwhere(state.passable)
    assert len(cells)
    clusters = 0
    for r, c in cells[rng.choice(len(cells), size=min(5, len(cells)), replace=False)]:
        x, y = grid.origin_x_m + (c + 0.5) * 0.05, grid.origin_y_m + (r + 0.5) * 0.05
        ref = legacy.frontier_regions_labelled(grid, x, y, clearance_m=RADIUS_M, min_cells=3)
        assert same_frontiers(frontier_regions(grid, x, y, clearance_m=RADIUS_M, min_cells=3,
                                               passable=state.passage(grid), band=state.band), ref)
        clusters += len(ref.points)
    assert clusters > 0
