"""The bounded search of ``geodesic`` finds scipy's chains, cell for cell, or says it cannot."""

from __future__ import annotations

import numpy as np

from services.belief import geodesic

CELL_M = 0.15


def random_case(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A random grid of cells (walls of any density), sources and targets on it (some not cells), a limit."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 60)), int(rng.integers(1, 60))
    reach = rng.random((h, w)) < rng.uniform(0.55, 1.0)
    if rng.random() < 0.3:  # long walls with gaps: many paths of equal length around them
        for r in range(2, h, int(rng.integers(3, 8))):
            reach[r, :] = False
            reach[r, rng.integers(0, w, size=int(rng.integers(1, 4)))] = True

    def cells(count: int) -> np.ndarray:
        flat = rng.integers(0, h * w, size=count)
        flat = np.where(reach.reshape(-1)[flat] | (rng.random(count) < 0.1), flat, -1)
        flat[rng.random(count) < 0.1] = -1
        return np.where((flat >= 0) & reach.reshape(-1)[np.maximum(flat, 0)], flat, -1).astype(np.int64)

    sources = cells(int(rng.integers(1, 12)))
    if len(sources) > 1 and rng.random() < 0.3:
        sources[-1] = sources[0]  # two visited places in one cell
    return reach, sources, cells(int(rng.integers(1, 25))), float(rng.uniform(0.1, 6.0))


def same(a: geodesic.Chains, b: geodesic.Chains) -> bool:
    return len(a) == len(b) and all(
        (x is None and y is None) or (x is not None and y is not None and x[0] == y[0] and np.array_equal(x[1], y[1]))
        for x, y in zip(a, b, strict=True))


def test_the_bounded_search_gives_scipys_chains_or_none_on_random_grids() -> None:
    resolved, found = 0, 0
    for seed in range(300):
        reach, sources, targets, limit_m = random_case(seed)
        ref = geodesic._chains_scipy(reach, sources, targets, cell_m=CELL_M, limit_m=limit_m)
        new = geodesic._chains_bounded(reach, sources, targets, cell_m=CELL_M, limit_m=limit_m)
        if new is None:
            continue
        assert same(new, ref), seed
        resolved += 1
        found += sum(c is not None and len(c[1]) > 3 for c in ref)
    assert resolved >= 200 and found >= 500, (resolved, found)  # not vacuous: most cases resolved, long chains


def test_a_tie_only_the_heap_decides_falls_back() -> None:
    """Two sources two cells from the target's row and column: its two 4-neighbours tie at one step."""
    reach = np.ones((3, 3), dtype=bool)
    sources, targets = np.array([2 * 3 + 0, 0 * 3 + 2]), np.array([2 * 3 + 2])
    assert geodesic._chains_bounded(reach, sources, targets, cell_m=CELL_M, limit_m=5.0) is None
    (chain,) = geodesic._chains_scipy(reach, sources, targets, cell_m=CELL_M, limit_m=5.0)
    assert chain is not None and len(chain[1]) == 3


def test_targets_beyond_the_limit_or_off_the_grid_get_no_chain() -> None:
    reach = np.ones((1, 20), dtype=bool)
    reach[0, 10] = False
    sources, targets = np.array([0]), np.array([5, 9, 15, -1])
    chains = geodesic._chains_bounded(reach, sources, targets, cell_m=CELL_M, limit_m=6 * CELL_M)
    assert chains is not None
    assert [c is None for c in chains] == [False, True, True, True]
    assert chains[0] is not None and chains[0][0] == 0 and chains[0][1].tolist() == [0, 1, 2, 3, 4, 5]
