import math

import numpy as np

from schemas.sweep import sweep_cells


def _cells(angles, ranges, *, x=0.0, y=0.0, shape=(100, 100)):
    return sweep_cells(shape, origin_x_m=-5.0, origin_y_m=-5.0, cell_m=0.1, x_m=x, y_m=y,
                       angles_rad=np.asarray(angles, dtype=float), ranges_m=np.asarray(ranges, dtype=float))


def _inside(drawn, x, y):
    r0, c0, inside = drawn
    r, c = int(math.floor((y + 5.0) / 0.1)) - r0, int(math.floor((x + 5.0) / 0.1)) - c0
    return 0 <= r < inside.shape[0] and 0 <= c < inside.shape[1] and bool(inside[r, c])


def test_a_full_sweep_fills_its_polygon_between_the_beams() -> None:
    angles = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)  # 45 degrees apart
    drawn = _cells(angles, np.full(8, 3.0))
    assert drawn is not None
    assert _inside(drawn, 2.5 * math.cos(math.pi / 8), 2.5 * math.sin(math.pi / 8))  # between two beams
    assert not _inside(drawn, 3.2, 0.0)  # beyond the end point


def test_a_fan_closes_at_the_sensor_not_across_its_blind_side() -> None:
    angles = np.linspace(-0.75 * math.pi, 0.75 * math.pi, 271)  # 270 degrees, blind toward -x
    drawn = _cells(angles, np.full(271, 3.0))
    assert drawn is not None
    assert _inside(drawn, 2.0, 0.0) and _inside(drawn, 0.0, 2.0)
    assert not _inside(drawn, -2.0, 0.0)  # behind the sensor: never in view


def test_the_beams_order_does_not_matter() -> None:
    rng = np.random.default_rng(3)
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    ranges = rng.uniform(1.0, 4.0, 90)
    order = rng.permutation(90)
    a, b = _cells(angles, ranges), _cells(angles[order], ranges[order])
    assert a is not None and b is not None
    assert a[:2] == b[:2] and np.array_equal(a[2], b[2])


def test_too_few_beams_or_a_polygon_off_the_grid_is_none() -> None:
    assert _cells([0.0, 1.0], [1.0, 1.0]) is None
    assert _cells(np.linspace(0.0, 6.0, 30), np.full(30, 1.0), x=50.0, y=50.0) is None
