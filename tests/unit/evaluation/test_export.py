"""Exports: the belief's grid as a world-frame ROS map, the cognitive map as JSON."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import yaml

from evaluation.export import cognitive_map, grid_to_world, write_cognitive_map, write_ros_map
from evaluation.report import believed_to_world
from schemas.belief import EdgeInfo, MapSnapshot, OccupancyGrid, PlaceInfo
from worlds.maps import load_world, read_map_yaml


def grid_of(cells: np.ndarray, *, origin=(0.0, 0.0), cell_m=0.2) -> OccupancyGrid:
    """An OccupancyGrid from cells in ROS order (row 0 the lowest y)."""
    cells = np.asarray(cells, np.int8)
    return OccupancyGrid(step=3, origin_x_m=origin[0], origin_y_m=origin[1], cell_m=cell_m,
                         width_cells=cells.shape[1], height_cells=cells.shape[0], data=cells.tobytes())


def test_identity_start_keeps_the_grid_and_flips_it_to_image_rows():
    cells = np.array([[0, 0, 100], [-1, 0, 0]])  # lowest row first
    image, x0, y0, res = grid_to_world(grid_of(cells, origin=(-0.4, 1.0)), (0.0, 0.0, 0.0))
    assert (x0, y0, res) == pytest.approx((-0.4, 1.0, 0.2))
    assert image.tolist() == [[205, 254, 254], [254, 254, 0]]


def test_a_start_pose_moves_and_turns_the_grid_into_the_world_frame():
    cells = np.full((5, 5), 0, np.int8)
    cells[0, 4] = 100  # believed cell x in [0.8, 1.0], y in [0, 0.2]
    start = (2.0, -1.0, math.pi / 2)
    image, x0, y0, res = grid_to_world(grid_of(cells), start)
    assert res == pytest.approx(0.2) and image.shape == (5, 5)
    bx, by = 0.9, 0.1
    wx, wy = believed_to_world(start, bx, by)
    row = image.shape[0] - 1 - math.floor((wy - y0) / res)
    col = math.floor((wx - x0) / res)
    assert image[row, col] == 0 and np.count_nonzero(image == 0) == 1


def test_an_oblique_start_halves_the_cell_and_keeps_the_area():
    cells = np.zeros((20, 30), np.int8)
    image, _, _, res = grid_to_world(grid_of(cells), (0.0, 0.0, 0.6))
    assert res == pytest.approx(0.1)
    assert np.count_nonzero(image == 254) * res**2 == pytest.approx(20 * 30 * 0.04, rel=0.03)


def test_an_empty_grid_cannot_be_exported():
    with pytest.raises(ValueError, match="empty"):
        grid_to_world(grid_of(np.zeros((0, 0))), (0.0, 0.0, 0.0))


def believed_grid_from_world(world, start, *, cell_m=0.2):
    """What a perfect lidar would have mapped: the true map sampled in the believed frame of ``start``."""
    sx, sy, syaw = start
    c, s = math.cos(syaw), math.sin(syaw)
    x0, y0, x1, y1 = world.extent
    corners = [(x0 - sx, y0 - sy), (x1 - sx, y0 - sy), (x0 - sx, y1 - sy), (x1 - sx, y1 - sy)]
    bxs = [c * dx + s * dy for dx, dy in corners]
    bys = [-s * dx + c * dy for dx, dy in corners]
    ox, oy = min(bxs), min(bys)
    w, h = int((max(bxs) - ox) / cell_m) + 1, int((max(bys) - oy) / cell_m) + 1
    cells = np.full((h, w), -1, np.int8)
    for r in range(h):
        for k in range(w):
            wx, wy = believed_to_world(start, ox + (k + 0.5) * cell_m, oy + (r + 0.5) * cell_m)
            row, col = world.cell_of(wx, wy)
            if world.in_bounds(row, col):
                cells[r, k] = 0 if world.is_free(wx, wy) else 100
    return grid_of(cells, origin=(ox, oy), cell_m=cell_m)


@pytest.mark.parametrize("start", [(0.13, 6.02, -0.28), (1.53, 4.72, 2.54), (0.5, 5.0, 0.0)])
def test_exported_map_loads_and_lies_on_the_true_map(tmp_path, start):
    world = load_world("warehouse_mini")
    yaml_path = write_ros_map(tmp_path, believed_grid_from_world(world, start), start, world="warehouse_mini")
    text = yaml_path.read_text()
    assert "WORLD (map) frame" in text and text.startswith("#")
    fields = yaml.safe_load(text)
    assert fields["mode"] == "trinary" and fields["origin"][2] == 0.0 and fields["image"] == "map.pgm"
    info = read_map_yaml(yaml_path)
    assert info.image == tmp_path / "map.pgm"
    pixels = cv2.imread(str(tmp_path / "map.pgm"), cv2.IMREAD_UNCHANGED)
    assert pixels.dtype == np.uint8 and set(np.unique(pixels)) <= {0, 205, 254}
    exported = load_world(str(yaml_path))
    rows, cols = np.nonzero(exported.free)
    points = [exported.cell_center(int(r), int(c)) for r, c in zip(rows, cols, strict=True)]
    truly_free = np.mean([world.is_free(x, y) for x, y in points])
    assert truly_free > 0.9
    assert exported.free_area_m2 == pytest.approx(world.free_area_m2, rel=0.25)


SNAPSHOT = MapSnapshot(
    seq=5, action_count=13, influence_radius_m=0.5, step_m=0.65,
    places=[PlaceInfo(place_id=0, x_m=0.0, y_m=0.0, visited=True, view_id=2, view_confidence=0.9, novelty_m2=1.5),
            PlaceInfo(place_id=1, x_m=0.65, y_m=0.0, visited=False, view_id=-1)],
    edges=[EdgeInfo(from_place_id=0, action=0, to_place_id=1, probability=0.8, count=8.0),
           EdgeInfo(from_place_id=0, action=0, to_place_id=-1, probability=0.2, count=2.0)])


def test_cognitive_map_has_both_frames_views_and_transitions(tmp_path):
    start = (1.0, 2.0, math.pi / 2)
    data = cognitive_map(SNAPSHOT, start, world="w")
    assert data["start_pose_world"] == {"x_m": 1.0, "y_m": 2.0, "yaw_rad": math.pi / 2}
    first, second = data["places"]
    assert first["believed"] == {"x_m": 0.0, "y_m": 0.0} and first["world"] == {"x_m": 1.0, "y_m": 2.0}
    assert second["world"] == pytest.approx({"x_m": 1.0, "y_m": 2.65})
    assert (first["visited"], first["view_id"], second["visited"], second["view_id"]) == (True, 2, False, -1)
    assert [(t["to_place_id"], t["blocked"], t["probability"]) for t in data["transitions"]] == [
        (1, False, 0.8), (-1, True, 0.2)]
    assert data["transitions"][0]["heading_believed_rad"] == pytest.approx(math.pi / 12, abs=1e-6)
    write_cognitive_map(tmp_path / "cogmap.json", SNAPSHOT, start, world="w")
    assert json.loads((tmp_path / "cogmap.json").read_text()) == json.loads(json.dumps(data))


def test_unknown_margins_are_cropped_to_one_cell():
    cells = np.full((10, 12), -1, np.int8)
    cells[4:6, 3:8] = 0
    image, x0, y0, _ = grid_to_world(grid_of(cells), (0.0, 0.0, 0.0))
    assert image.shape == (4, 7) and (x0, y0) == pytest.approx((0.4, 0.6))
    assert np.count_nonzero(image == 254) == 10 and set(image[0]) == {205}


def test_exports_are_written_durably(tmp_path, monkeypatch):
    """The map and the cognitive map go through ``runtime.files.write_atomic`` (fsync'd), no temporary file left."""
    import os

    synced: list[int] = []
    fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), fsync(fd))[1])
    write_cognitive_map(tmp_path / "cogmap.json", SNAPSHOT, (0.0, 0.0, 0.0), world="w")
    assert len(synced) >= 2
    synced.clear()
    write_ros_map(tmp_path, grid_of(np.zeros((3, 4), np.int8)), (0.0, 0.0, 0.0), world="w")
    assert len(synced) >= 4  # two files, each with its folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cogmap.json", "map.pgm", "map.yaml"]
