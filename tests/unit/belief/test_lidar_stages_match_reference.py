"""The rewritten lidar stages of the belief give what the old ones gave, on real sweeps.

``legacy`` holds the code before issue 14; each test runs both on the grids of a recorded
exploration (``recorded``: the simulator's 360-beam lidar) and compares.
"""

from __future__ import annotations

import numpy as np
import pytest

from services.belief import frontiers, novelty, visibility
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
        for f in (fan, coarse):
            new = novelty.expected_novelty(b.grid, xy, f)
            old = legacy.expected_novelty(b.grid, xy, f)
            np.testing.assert_allclose(new, old, rtol=1e-12, atol=1e-12)


@pytest.mark.timeout(600)
def test_scan_match_scores_are_unchanged(beliefs: list[Belief]) -> None:
    for b in beliefs[2::5]:
        assert b.grid is not None
        np.testing.assert_array_equal(visibility.opaque_cells(b.grid), legacy.opaque_mask(b.grid))


@pytest.mark.timeout(600)
def test_frontier_regions_are_the_same(beliefs: list[Belief]) -> None:
    cfg = BeliefConfig()
    for b in beliefs:
        assert b.grid is not None
        new = frontiers.frontier_regions(b.grid, b.believed_x_m, b.believed_y_m, clearance_m=cfg.body.radius_m,
                                         min_cells=cfg.frontier_min_cells)
        old = legacy.frontier_regions(b.grid, b.believed_x_m, b.believed_y_m, clearance_m=cfg.body.radius_m,
                                      min_cells=cfg.frontier_min_cells)
        np.testing.assert_array_equal(new.points, old.points)
        np.testing.assert_array_equal(new.sizes, old.sizes)
        np.testing.assert_array_equal(new.reachable, old.reachable)
        assert (new.row0, new.col0) == (old.row0, old.col0)
