"""The compiled sweep sampling (``raycast.sweep_free_cells``) gives the cells of numpy's float operations."""

from __future__ import annotations

import numpy as np
import pytest

from services.belief.raycast import sweep_free_cells
from services.belief.visibility import VisibilityGrid, scan_angles
from tests.unit.belief.recorded import recorded


def numpy_free_cells(grid: VisibilityGrid, x_m: float, y_m: float, cos: np.ndarray, sin: np.ndarray,
                     r: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``integrate_scan``'s free samples as numpy computed them before the kernel."""
    c = grid.cell_m
    free_mask = t[None, :] < (r[:, None] - 0.5 * c)
    fr, fc, fin = grid.cells(x_m + cos[:, None] * t[None, :], y_m + sin[:, None] * t[None, :])
    keep = free_mask & fin
    return fr[keep], fc[keep]


@pytest.mark.timeout(300)
def test_the_compiled_samples_are_numpys() -> None:
    rng = np.random.default_rng(3)
    grid = VisibilityGrid.empty(0.3, -0.7, extent_m=30.0, cell_m=0.05)
    for obs in recorded(40, "warehouse_small")[::4]:
        assert obs.scan is not None
        ranges = np.frombuffer(obs.scan.ranges_m, dtype="<f4").astype(np.float64)
        ok = np.isfinite(ranges) & (ranges >= obs.scan.range_min_m)
        r = np.minimum(ranges[ok], obs.scan.range_max_m)
        for _ in range(3):  # poses off the lattice, some near the grid's edge
            x, y = rng.uniform(-16.0, 16.0, 2)
            a = scan_angles(obs.scan)[ok] + rng.uniform(-np.pi, np.pi)
            cos, sin = np.cos(a), np.sin(a)
            t = np.arange(0.0, obs.scan.range_max_m, 0.5 * grid.cell_m)
            rows, cols = sweep_free_cells(x, y, cos, sin, r - 0.5 * grid.cell_m, t, origin_x_m=grid.origin_x_m,
                                          origin_y_m=grid.origin_y_m, cell_m=grid.cell_m, shape=grid.shape)
            ref_rows, ref_cols = numpy_free_cells(grid, x, y, cos, sin, r, t)
            np.testing.assert_array_equal(rows, ref_rows)
            np.testing.assert_array_equal(cols, ref_cols)
