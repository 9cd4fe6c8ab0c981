"""The compiled segment test (``raycast.segments_clear``) answers as the numpy ``clear_many`` did."""

from __future__ import annotations

import numpy as np
import pytest

from services.belief.passage import Passage
from tests.unit.belief import legacy


@pytest.mark.parametrize("seed", range(20))
def test_clear_many_is_the_numpy_version(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cell_m = float(rng.choice([0.05, 0.1, 0.15]))
    ok = rng.random((int(rng.integers(1, 60)), int(rng.integers(1, 60)))) < rng.uniform(0.5, 1.0)
    if rng.random() < 0.5:
        ok = ok[::2, 1:]  # a strided view, as the grid state's window is
    p = Passage(ok, int(rng.integers(-5, 5)), int(rng.integers(-5, 5)), float(rng.uniform(-1, 1)),
                float(rng.uniform(-1, 1)), cell_m)
    for _ in range(30):
        x_m = p.origin_x_m + (p.col0 + rng.uniform(-2, ok.shape[1] + 2)) * cell_m
        y_m = p.origin_y_m + (p.row0 + rng.uniform(-2, ok.shape[0] + 2)) * cell_m
        if rng.random() < 0.3:  # on cell corners, where the floor decides
            x_m = p.origin_x_m + (p.col0 + int(rng.integers(0, ok.shape[1] + 1))) * cell_m
            y_m = p.origin_y_m + (p.row0 + int(rng.integers(0, ok.shape[0] + 1))) * cell_m
        offsets = rng.normal(0.0, rng.uniform(0.01, 2.0), size=(int(rng.integers(0, 14)), 2))
        if rng.random() < 0.3:
            offsets = np.round(offsets / cell_m) * cell_m
        skip_m = float(rng.choice([0.0, 0.22, rng.uniform(0, 1)]))
        np.testing.assert_array_equal(p.clear_many(x_m, y_m, offsets, skip_m=skip_m),
                                      legacy.clear_many(p, x_m, y_m, offsets, skip_m=skip_m))
