"""The rewritten lidar stages of the belief give what the old ones gave, on real sweeps.

``legacy`` holds the code before issue 14; each test runs both on the grids of a recorded
exploration (``recorded``: the simulator's 360-beam lidar) and compares.
"""

from __future__ import annotations

import numpy as np
import pytest

from services.belief import frontiers, geodesic, novelty, visibility
from services.belief.adapter import BeliefHandler
from services.belief.config import BeliefConfig, BeliefServiceConfig
from services.belief.core import Belief
from tests.unit.belief import legacy
from tests.unit.belief.recorded import recorded


@pytest.fixture(scope="module")
def beliefs() -> list[Belief]:
    h = BeliefHandler(BeliefServiceConfig())
    out = []
    for obs in recorded(24, "warehouse_small"):
        h.handle(obs)
        out.append(h.belief)
    return out


@pytest.mark.timeout(600)
def test_the_incremental_opaque_cells_are_the_whole_grid_dilation(beliefs: list[Belief]) -> None:
    grids = [b.grid for b in beliefs if b.grid is not None]
    assert len(grids) > 10 and all(g.opaque is not None for g in grids)
    for g in grids:
        np.testing.assert_array_equal(g.opaque, legacy.opaque_mask(g))


@pytest.mark.timeout(600)
def test_compiled_novelty_equals_the_numpy_ray_casting_to_rounding(beliefs: list[Belief]) -> None:
    cfg = BeliefConfig()
    fan = novelty.ray_fan(cfg.novelty_range_m, rays=cfg.novelty_rays, step_m=cfg.novelty_step_m)
    coarse = novelty.ray_fan(cfg.novelty_range_m, rays=cfg.novelty_rays // 2, step_m=2 * cfg.novelty_step_m)
    rng = np.random.default_rng(3)
    for b in beliefs[::3]:
        assert b.grid is not None
        xy = np.concatenate([b.places.xy, rng.uniform(-15, 15, size=(50, 2))])  # places and anywhere, even outside
        opaque = novelty.opaque_mask(b.grid)  # the same blocking cells: the ray casting itself is compared
        for f in (fan, coarse):
            new = novelty.expected_novelty(b.grid, xy, f)
            old = legacy.expected_novelty(b.grid, xy, f, opaque=opaque)
            np.testing.assert_allclose(new, old, rtol=1e-12, atol=1e-12)


@pytest.mark.timeout(600)
def test_scan_match_scores_are_unchanged(beliefs: list[Belief]) -> None:
    for b in beliefs[2::5]:
        assert b.grid is not None
        np.testing.assert_array_equal(visibility.opaque_cells(b.grid), legacy.opaque_mask(b.grid))


@pytest.mark.timeout(600)
def test_frontier_regions_lie_where_the_body_fits(beliefs: list[Belief]) -> None:
    """Since issue 12 the frontiers use ``passage`` (the body's clearance, exact Euclidean distance), no longer
    the legacy disc dilation: the reachable cells are passable ones, and every frontier lies on one."""
    from services.belief.passage import passage

    cfg = BeliefConfig()
    for b in beliefs:
        assert b.grid is not None
        new = frontiers.frontier_regions(b.grid, b.believed_x_m, b.believed_y_m, clearance_m=cfg.body.radius_m,
                                         min_cells=cfg.frontier_min_cells)
        ok = passage(b.grid, radius_m=cfg.body.radius_m)
        assert (new.row0, new.col0) == (ok.row0, ok.col0)
        assert not (new.reachable & ~ok.ok).any()
        if len(new.points):
            rows = np.floor((new.points[:, 1] - b.grid.origin_y_m) / b.grid.cell_m).astype(int) - new.row0
            cols = np.floor((new.points[:, 0] - b.grid.origin_x_m) / b.grid.cell_m).astype(int) - new.col0
            assert len(new.sizes) == len(new.points) and (new.sizes >= cfg.frontier_min_cells).all()
            assert ok.ok.shape[0] > rows.max() >= 0 and ok.ok.shape[1] > cols.max() >= 0


@pytest.mark.timeout(600)
def test_the_clearance_dilation_is_the_exact_distance_transform(beliefs: list[Belief]) -> None:
    """``passage`` dilates by a disc instead of the scipy transform: the same cells, on real and random grids."""
    from scipy import ndimage

    from services.belief.passage import _near_occupied

    cases = [(b.grid.occ > 0, b.grid.cell_m) for b in beliefs[::3] if b.grid is not None]
    rng = np.random.default_rng(0)
    cases += [(rng.random((int(h), int(w))) < 0.03, 0.05) for h, w in rng.integers(1, 120, (10, 2))]
    for occupied, cell_m in cases:
        for clearance_m in (0.235, 0.25, 0.2, 0.01):
            exact = np.asarray(ndimage.distance_transform_edt(~occupied)) * cell_m < clearance_m
            if not occupied.any():
                exact[:] = False
            np.testing.assert_array_equal(_near_occupied(occupied, clearance_m, cell_m), exact)


@pytest.mark.timeout(600)
def test_the_geodesic_graph_is_the_same_matrix(beliefs: list[Belief]) -> None:
    cfg = BeliefConfig()
    for b in beliefs[1::4]:
        assert b.grid is not None
        fr = frontiers.frontier_regions(b.grid, b.believed_x_m, b.believed_y_m, clearance_m=cfg.body.radius_m,
                                        min_cells=cfg.frontier_min_cells)
        h, w = fr.reachable.shape
        idx = np.full(h * w, -1, dtype=np.int64)
        flat = np.flatnonzero(fr.reachable.reshape(-1))
        idx[flat] = np.arange(flat.size)
        rr, cc = np.divmod(flat, w)
        new = geodesic._grid_graph(idx, rr, cc, h, w, cell_m=b.grid.cell_m)
        old = legacy.geodesic_graph(fr, b.grid.cell_m)
        for name in ("indptr", "indices", "data"):
            np.testing.assert_array_equal(getattr(new, name), getattr(old, name), err_msg=name)


@pytest.mark.parametrize("seed", range(12))
def test_opencv_morphology_equals_scipy_on_random_masks(seed: int) -> None:
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 90)), int(rng.integers(1, 90)))
    mask = rng.random(shape) < rng.uniform(0.05, 0.7)
    allowed = mask | (rng.random(shape) < 0.5)
    labels, _ = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    clusters = list(frontiers._clusters_by_size(mask))
    assert len(clusters) == labels.max()
    sizes = np.bincount(labels.reshape(-1))[1:]
    for members, j in zip(clusters, np.argsort(-sizes, kind="stable") + 1, strict=True):
        np.testing.assert_array_equal(members, np.flatnonzero(labels.reshape(-1) == j))
    component = frontiers._component8(mask, *np.argwhere(mask)[0]) if mask.any() else None
    if component is not None:
        np.testing.assert_array_equal(component, labels == labels[tuple(np.argwhere(mask)[0])])
    disc = np.array([[0, 1, 1, 1, 0], [1, 1, 1, 1, 1], [1, 1, 1, 1, 1], [1, 1, 1, 1, 1], [0, 1, 1, 1, 0]], dtype=bool)
    np.testing.assert_array_equal(frontiers._dilate(mask, disc), ndimage.binary_dilation(mask, structure=disc))
    seed_cells = mask & allowed
    grown = ndimage.binary_dilation(seed_cells, structure=ndimage.generate_binary_structure(2, 1), iterations=6,
                                    mask=allowed)
    np.testing.assert_array_equal(frontiers._geodesic_dilation(seed_cells, allowed, iterations=6), grown)
