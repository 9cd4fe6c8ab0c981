"""Frontier regions of the visibility grid and their links into the place graph, on hand-built grids."""

import math

import numpy as np

from schemas.geometry import sector_of
from services.belief.config import BeliefConfig
from services.belief.frontiers import frontier_regions, link_frontiers
from services.belief.geodesic import geodesic_paths
from services.belief.graph import BLOCKED, MapEditor, PlaceMap, row_probabilities
from services.belief.visibility import VisibilityGrid

CELL = 0.2


def _grid(seen: np.ndarray, occ: np.ndarray) -> VisibilityGrid:
    """A grid whose cell [0, 0] has its lower-left corner at (0, 0)."""
    return VisibilityGrid(seen=seen, occ=occ.astype(np.int8), origin_x_m=0.0, origin_y_m=0.0, cell_m=CELL)


def _corridor_into_the_unknown() -> VisibilityGrid:
    """A seen corridor y in [0.4, 2.0] m, x in [0.4, 4.0] m, walls around, open (unseen) east of x = 4 m.

    A second, unseen room lies behind the north wall.
    """
    seen = np.zeros((20, 40), dtype=bool)
    occ = np.zeros((20, 40), dtype=np.int8)
    seen[1:11, 1:20] = True  # rows 1..10 (y 0.2..2.2), cols 1..19 (x 0.2..4.0)
    occ[1, 1:20] = 2  # south wall
    occ[10, 1:20] = 2  # north wall (the unseen room is behind it)
    occ[1:11, 1] = 2  # west wall
    return _grid(seen, occ)


def test_a_frontier_is_at_the_open_end_and_never_behind_a_wall():
    g = _corridor_into_the_unknown()
    fr = frontier_regions(g, 1.0, 1.2, clearance_m=0.22, min_cells=3)
    assert len(fr.points) == 1
    x, y = fr.points[0]
    assert 2.6 < x <= 4.0 and 0.6 < y < 1.8  # at the east mouth, not at the north wall
    assert fr.sizes[0] >= 3


def test_nothing_is_a_frontier_when_the_robot_cannot_get_there():
    g = _corridor_into_the_unknown()
    occ = g.occ.copy()
    occ[1:11, 10] = 2  # a wall across the corridor between the robot and the open end
    fr = frontier_regions(_grid(g.seen, occ), 1.0, 1.2, clearance_m=0.22, min_cells=3)
    assert len(fr.points) == 0


def test_a_geodesic_path_goes_around_a_wall():
    g = _corridor_into_the_unknown()
    occ = g.occ.copy()
    occ[1:7, 10] = 2  # a half wall: the way east is along its north end
    fr = frontier_regions(_grid(g.seen, occ), 1.0, 1.2, clearance_m=0.22, min_cells=3)
    (found,) = geodesic_paths(fr, g, np.array([[1.0, 0.7]]), np.array([[3.6, 0.7]]), limit_m=20.0)
    assert found is not None and found[0] == 0
    path = found[1]
    assert path[:, 1].max() > 1.4  # around the end of the wall (y = 1.4 m)
    assert np.all(np.hypot(*np.diff(path, axis=0).T) < 0.3)  # cell to cell


def test_a_chain_behind_a_blocked_visited_neighbour_gets_linked():
    cfg = BeliefConfig()
    g = _corridor_into_the_unknown()
    editor = MapEditor(PlaceMap.empty(0.5))
    here = editor.add_place(1.0, 1.2, visited=True)
    orphan = editor.add_place(3.7, 1.2, visited=False)  # the end of a hypothetical chain, at the mouth
    east = sector_of(0.0, cfg.body.sector_count)
    kw = {"max_targets": cfg.max_targets, "count_cap": cfg.count_cap}
    editor.update_row(here, east, BLOCKED, 30.0, **kw)  # the coarse sectors said: blocked
    links, floors = link_frontiers(editor, g, 1.0, 1.2, frozenset(), cfg)
    assert (here, orphan) in links
    assert floors[orphan] >= 3 * CELL  # worth a look even if the ray casting sees nothing
    # Follow the predicted transitions from `here`: every hop is at least as likely as BLOCKED.
    place, hops = here, 0
    while place != orphan and hops < 10:
        best = None
        for action in range(cfg.body.sector_count):
            for target, p, _ in row_probabilities(editor.row(place, action)):
                if target not in (BLOCKED, place) and editor.xy[target, 0] > editor.xy[place, 0] + 0.1:
                    if best is None or p > best[1]:
                        best = (target, p)
        assert best is not None and best[1] >= 0.5
        place, hops = best[0], hops + 1
    assert place == orphan
    assert hops == math.ceil(2.7 / cfg.body.step_m - 0.25)
    again, _ = link_frontiers(editor, g, 1.0, 1.2, links, cfg)
    assert again == links  # each pair once


def test_a_visited_frontier_place_is_left_to_the_ray_casting():
    cfg = BeliefConfig()
    g = _corridor_into_the_unknown()
    editor = MapEditor(PlaceMap.empty(0.5))
    editor.add_place(1.0, 1.2, visited=True)
    editor.add_place(3.7, 1.2, visited=True)
    links, floors = link_frontiers(editor, g, 1.0, 1.2, frozenset(), cfg)
    assert not links and not floors


def _room_with_holey_walls(*, door: bool) -> VisibilityGrid:
    """A seen 4 m x 3 m room on 0.05 m cells whose walls the beams hit with a one-cell hole every 4 cells.

    Unseen space all around; with ``door``, the east wall has a 0.8 m opening into it.
    """
    cell = 0.05
    seen = np.zeros((100, 120), dtype=bool)
    occ = np.zeros((100, 120), dtype=np.int8)
    seen[20:81, 20:101] = True
    for r, c in [(20, slice(20, 101)), (80, slice(20, 101)), (slice(20, 81), 20), (slice(20, 81), 100)]:
        occ[r, c] = 2
    occ[20, 22::4] = occ[80, 22::4] = 0  # the holes: seen free cells between two beams' hits
    occ[22::4, 20] = occ[22::4, 100] = 0
    if door:
        occ[40:56, 100] = 0
    return VisibilityGrid(seen=seen, occ=occ, origin_x_m=0.0, origin_y_m=0.0, cell_m=cell)


def test_unseen_space_does_not_leak_through_the_holes_of_a_wall():
    """Beams hit a wall every few centimetres; the unseen space behind it is no frontier (issue 12)."""
    fr = frontier_regions(_room_with_holey_walls(door=False), 2.5, 2.5, clearance_m=0.22, min_cells=3)
    assert len(fr.points) == 0


def test_a_door_in_a_holey_wall_is_a_frontier():
    fr = frontier_regions(_room_with_holey_walls(door=True), 2.5, 2.5, clearance_m=0.22, min_cells=3)
    assert len(fr.points) == 1
    x, y = fr.points[0]
    assert 4.3 < x < 5.05 and 1.9 < y < 2.9


def test_reaches_is_the_reachable_cell_of_the_point():
    g = _corridor_into_the_unknown()
    fr = frontier_regions(g, 1.0, 1.2, clearance_m=0.22, min_cells=3)
    rng = np.random.default_rng(0)
    h, w = fr.reachable.shape
    for x, y in rng.uniform(-1.0, 9.0, size=(400, 2)):
        r, c = math.floor(y / CELL) - fr.row0, math.floor(x / CELL) - fr.col0
        inside = 0 <= math.floor(y / CELL) < g.shape[0] and 0 <= math.floor(x / CELL) < g.shape[1]
        expected = inside and 0 <= r < h and 0 <= c < w and bool(fr.reachable[r, c])
        assert fr.reaches(g, float(x), float(y)) == expected
    assert fr.reaches(g, 1.0, 1.2) and not fr.reaches(g, -0.1, 1.2)


def test_a_frontier_seen_close_up_from_a_visited_place_promises_no_more_than_the_ray_casting():
    # what is left at a frontier the robot swept in plain view from 1.2 m cannot be seen (inside an
    # obstacle, behind a grazed face): the bookstore's such floors drew it 90 m for 0.3 % coverage
    cfg = BeliefConfig()
    g = _corridor_into_the_unknown()
    x, y = frontier_regions(g, 1.0, 1.2, clearance_m=0.22, min_cells=3).points[0]
    editor = MapEditor(PlaceMap.empty(0.5))
    here = editor.add_place(x - 1.2, y, visited=True)
    orphan = editor.add_place(x, y, visited=False)
    _, floors = link_frontiers(editor, g, x - 1.2, y, frozenset(), cfg)
    assert orphan not in floors
    _, floors = link_frontiers(editor, g, x - 1.2, y, frozenset(), cfg.model_copy(update={"frontier_looked_m": 0.0}))
    assert floors[orphan] > 0.0
    assert here not in floors


def test_a_frontier_a_wall_hid_from_the_visited_place_keeps_its_floor():
    cfg = BeliefConfig()
    g = _corridor_into_the_unknown()
    occ = g.occ.copy()
    occ[1:7, 10] = 2  # a half wall (x 2.0-2.2 m, y up to 1.4 m) between the place and the mouth
    g = _grid(g.seen, occ)
    x, y = frontier_regions(g, 1.8, 0.7, clearance_m=0.22, min_cells=3).points[0]
    assert math.hypot(x - 1.8, y - 0.7) < cfg.frontier_looked_m
    editor = MapEditor(PlaceMap.empty(0.5))
    editor.add_place(1.8, 0.7, visited=True)
    orphan = editor.add_place(x, y, visited=False)
    _, floors = link_frontiers(editor, g, 1.8, 0.7, frozenset(), cfg)
    assert floors[orphan] > 0.0
