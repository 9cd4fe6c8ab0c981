import math

import numpy as np
import pytest

from evaluation.paths import grid_distances, inflate


def test_straight_and_diagonal_distances_on_an_open_grid():
    free = np.ones((11, 11), bool)
    d = grid_distances(free, (5, 5), resolution_m=0.1)
    assert d[5, 10] == pytest.approx(0.5)
    assert d[0, 0] == pytest.approx(5 * math.sqrt(2) * 0.1)


def test_a_wall_makes_the_path_go_around():
    free = np.ones((11, 11), bool)
    free[1:11, 5] = False
    d = grid_distances(free, (10, 0), resolution_m=1.0)
    assert d[10, 10] > 10
    assert np.isfinite(d[10, 10])
    free[0, 5] = False
    assert np.isinf(grid_distances(free, (10, 0), resolution_m=1.0)[10, 10])


def test_inflate_keeps_cells_away_from_walls():
    free = np.ones((9, 9), bool)
    free[:, 0] = False
    grown = inflate(free, radius_cells=2)
    assert not grown[:, 1:3].any() and grown[4, 4]
