import math

import numpy as np
import pytest

from schemas.geometry import reverse_action, sector_of
from services.belief.expansion import corridor_clear, rotate_sectors
from services.belief.graph import (
    BLOCKED,
    MapEditor,
    PlaceMap,
    add_to_row,
)


def test_add_to_row_floors_at_zero_and_removes_the_entry():
    row = add_to_row(((3, 4.0),), 3, -7.0, max_targets=4, count_cap=100)
    assert row == ()


def test_add_to_row_keeps_max_targets_and_never_drops_the_updated_one():
    row = ((1, 1.0), (2, 2.0), (BLOCKED, 9.0))
    row = add_to_row(row, 3, 0.5, max_targets=2, count_cap=100)
    assert dict(row) == {2: 2.0, 3: 0.5, BLOCKED: 9.0}


def test_add_to_row_scales_to_the_cap():
    row = add_to_row(((1, 50.0),), BLOCKED, 50.0, max_targets=4, count_cap=60)
    assert sum(c for _, c in row) == pytest.approx(60)
    assert dict(row)[1] == pytest.approx(30)


def test_sectors_and_reverse_actions():
    assert sector_of(math.radians(15), 12) == 0
    assert sector_of(math.radians(-15), 12) == 11
    assert [reverse_action(k, 12) for k in (0, 3, 6, 11, 12)] == [6, 9, 0, 5, 12]


def test_rotate_sectors_shifts_and_takes_the_minimum_when_not_aligned():
    free = np.arange(12, dtype=float)
    assert rotate_sectors(free, 0.0).tolist() == free.tolist()
    assert rotate_sectors(free, 2 * math.pi / 12)[0] == 11
    assert rotate_sectors(free, 0.1)[5] == 4


def test_corridor_never_beyond_free_distance_minus_radius():
    free = np.full(12, 5.0)
    free[0] = 0.8
    d = math.radians(15)
    assert corridor_clear(0.55 * math.cos(d), 0.55 * math.sin(d), free, radius_m=0.22)
    assert not corridor_clear(0.62 * math.cos(d), 0.62 * math.sin(d), free, radius_m=0.22)


def test_corridor_uses_the_neighbouring_sectors():
    free = np.full(12, 5.0)
    free[0] = 0.5  # an obstacle at 0.5 m somewhere in [0, 30) degrees
    d = math.radians(35)  # path in sector 1, close to sector 0's edge
    assert not corridor_clear(0.65 * math.cos(d), 0.65 * math.sin(d), free, radius_m=0.22)
    d = math.radians(80)
    assert corridor_clear(0.65 * math.cos(d), 0.65 * math.sin(d), free, radius_m=0.22)


def test_editor_is_copy_on_write_and_grid_lookups_see_new_places():
    base = PlaceMap.empty(0.5)
    ed = MapEditor(base)
    a = ed.add_place(0.0, 0.0, visited=True)
    b = ed.add_place(0.6, 0.0, visited=False)
    ed.update_row(a, 0, b, 5.0, max_targets=4, count_cap=60)
    m1 = ed.freeze()
    ed2 = MapEditor(m1)
    ed2.update_row(a, 0, b, 5.0, max_targets=4, count_cap=60)
    ed2.add_view(b, 3, 1.0)
    m2 = ed2.freeze()
    assert m1.row(a, 0) == ((b, 5.0),) and m2.row(a, 0) == ((b, 10.0),)
    assert m1.view_counts[b] == {} and m2.view_counts[b] == {3: 1.0}
    assert m2.near(0.55, 0.05, 0.2) == [b]
    assert m2.nearest(0.0, 0.0, 1.0, exclude=a) == b
    assert base.place_count == 0


def _add_to_row_before(row, target, delta, *, max_targets, count_cap):  # type: ignore[no-untyped-def]
    """``add_to_row`` as it was before its shortcuts (the reference of the test below)."""
    counts = dict(row)
    counts[target] = max(0.0, counts.get(target, 0.0) + delta)
    counts = {t: c for t, c in counts.items() if c > 0.0}
    places = [t for t in counts if t != BLOCKED]
    while len(places) > max_targets:
        weakest = min((t for t in places if t != target), key=lambda t: (counts[t], t))
        del counts[weakest]
        places.remove(weakest)
    total = sum(counts.values())
    if total > count_cap:
        scale = count_cap / total
        counts = {t: c * scale for t, c in counts.items()}
    return tuple(sorted(counts.items()))


def test_add_to_row_is_the_same_row_as_before_its_shortcuts():
    import random

    rng = random.Random(7)
    for _ in range(3000):
        targets = rng.sample(range(-1, 9), rng.randint(0, 7))
        row = tuple(sorted((t, rng.choice([0.0, rng.uniform(0.0, 3.0)])) for t in targets))
        target = rng.randint(-1, 9)
        delta = rng.uniform(-3.0, 3.0)
        kw = {"max_targets": rng.randint(1, 5), "count_cap": rng.choice([2.0, 6.0, 100.0])}
        assert add_to_row(row, target, delta, **kw) == _add_to_row_before(row, target, delta, **kw)
