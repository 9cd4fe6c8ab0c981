from __future__ import annotations

import math
import re

import cv2
import numpy as np
import pytest

from worlds.errors import WorldError
from worlds.maps import (
    WORLD_NAMES,
    WORLDS_DIR,
    boundary_segments,
    default_start,
    load_world,
    read_map_yaml,
    start_poses,
    world_from_grid,
)

# Free areas of SOURCES.md (low band), m².
SOURCES_FREE_M2 = {
    "warehouse_mini": 22.6,
    "warehouse_small": 71.9,
    "warehouse_large": 237.5,
    "aws_small_warehouse_slam": 234.3,
    "bookstore": 155.0,
    "depot": 422.0,
}


@pytest.mark.parametrize("name", WORLD_NAMES)
def test_free_area_matches_sources(name: str) -> None:
    world = load_world(name)
    assert world.free_area_m2 == pytest.approx(SOURCES_FREE_M2[name], rel=0.02)


@pytest.mark.parametrize("name", WORLD_NAMES)
def test_tall_band_contains_low_band_and_every_tall_cell_is_labelled(name: str) -> None:
    world = load_world(name)
    assert np.all(world.tall_solid[world.solid])
    assert np.all(world.labels[world.tall_solid] > 0)
    assert np.all(world.labels[~world.tall_solid] == 0)
    assert world.labels.max() < len(world.appearances)


def test_large_warehouse_objects_get_their_own_look() -> None:
    world = load_world("warehouse_large")
    names = [a.name for a in world.appearances]
    assert sum(n.startswith("aws_robomaker_warehouse") for n in names) >= 20
    colours = {a.colour_bgr for a in world.appearances[1:]}
    assert len(colours) >= 15
    # The bin at (-1.6, 7.7) is labelled as the trash can model.
    row, col = world.cell_of(-1.6, 7.7)
    assert "TrashCan" in world.appearances[world.labels[row, col]].name


def test_load_by_path_equals_load_by_name() -> None:
    a = load_world("warehouse_mini")
    b = load_world(str(WORLDS_DIR / "warehouse_mini.yaml"))
    assert np.array_equal(a.solid, b.solid) and a.origin_x_m == b.origin_x_m


def test_minimal_yaml_and_png_image(tmp_path) -> None:
    img = np.full((20, 30), 254, np.uint8)
    img[:, :2] = 0
    img[5, 10] = 205
    cv2.imwrite(str(tmp_path / "tiny.png"), img)
    (tmp_path / "tiny.yaml").write_text("image: tiny.png\nresolution: 0.1\n")
    world = load_world(str(tmp_path / "tiny.yaml"))
    assert world.origin_x_m == 0.0 and world.origin_y_m == 0.0 and world.starts == ()
    assert world.free_area_m2 == pytest.approx((20 * 28 - 1) * 0.01)
    # Row 5 from the top is y in [1.4, 1.5]: unknown (205) is solid.
    assert not world.is_free(1.05, 1.45) and world.is_free(1.05, 1.55)
    x, y, _ = default_start(world)
    assert world.is_free(x, y) and world.clearance_m(x, y) >= 0.5


def test_slam_png_thresholds() -> None:
    world = load_world("aws_small_warehouse_slam")
    x, y, _ = default_start(world)
    assert world.clearance_m(x, y) >= 0.5
    assert abs(x) < 3 and abs(y) < 3


BAD_YAML = {
    "not a mapping": ("- image: x.pgm\n- resolution: 0.05\n", "mapping"),
    "a scalar": ("just words\n", "mapping"),
    "empty": ("", "mapping"),
    "not yaml": ("image: [x.pgm\nresolution: 0.05\n", "not valid yaml at line"),
    "no image": ("resolution: 0.05\n", "needs 'image'"),
    "no resolution": ("image: x.pgm\n", "needs 'resolution'"),
    "resolution abc": ("image: x.pgm\nresolution: abc\n", "resolution must be a number, got 'abc'"),
    "resolution zero": ("image: x.pgm\nresolution: 0\n", "resolution must be > 0"),
    "resolution negative": ("image: x.pgm\nresolution: -0.05\n", "resolution must be > 0"),
    "resolution bool": ("image: x.pgm\nresolution: true\n", "resolution must be a number"),
    "origin one number": ("image: x.pgm\nresolution: 0.05\norigin: [1.0]\n", "origin must be a list of 2 or 3"),
    "origin four numbers": ("image: x.pgm\nresolution: 0.05\norigin: [1, 2, 0, 4]\n", "origin must be"),
    "origin words": ("image: x.pgm\nresolution: 0.05\norigin: [a, b, 0]\n", "origin must be"),
    "origin scalar": ("image: x.pgm\nresolution: 0.05\norigin: 3\n", "origin must be"),
    "origin rotated": ("image: x.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n", "rotated map origins"),
    "negate 2": ("image: x.pgm\nresolution: 0.05\nnegate: 2\n", "negate must be 0 or 1"),
    "thresholds swapped": ("image: x.pgm\nresolution: 0.05\nfree_thresh: 0.7\noccupied_thresh: 0.2\n",
                           "free_thresh <= occupied_thresh"),
    "raw mode": ("image: x.pgm\nresolution: 0.05\nmode: raw\n", "mode must be trinary or scale"),
    "image a list": ("image: [a, b]\nresolution: 0.05\n", "image must be a file name"),
}


@pytest.mark.parametrize("case", sorted(BAD_YAML))
def test_bad_yaml_is_one_clear_world_error(tmp_path, case: str) -> None:
    text, message = BAD_YAML[case]
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(WorldError, match=re.escape(message)) as caught:
        load_world(str(tmp_path / "bad.yaml"))
    assert "\n" not in str(caught.value) and str(tmp_path / "bad.yaml") in str(caught.value)


def test_missing_yaml_file_is_a_world_error(tmp_path) -> None:
    with pytest.raises(WorldError, match="cannot read map yaml .*No such file"):
        read_map_yaml(tmp_path / "none.yaml")


def test_missing_and_non_image_map_files_are_world_errors(tmp_path) -> None:
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\n")
    with pytest.raises(WorldError, match="does not exist"):
        load_world(str(tmp_path / "m.yaml"))
    (tmp_path / "m.pgm").write_text("this is not a picture\n")
    with pytest.raises(WorldError, match="not a readable image"):
        load_world(str(tmp_path / "m.yaml"))


def test_block_list_origin_quoted_values_and_ros_defaults(tmp_path) -> None:
    img = np.full((10, 10), 254, np.uint8)
    cv2.imwrite(str(tmp_path / "my map.png"), img)
    (tmp_path / "m.yaml").write_text(
        "# a map written by another tool\n"
        "image: 'my map.png'   # quoted, with a space\n"
        'resolution: "0.1"\n'
        "origin:\n  - -1.5\n  - 2\n  - 0.0\n"
        'mode: "trinary"\n')
    info = read_map_yaml(tmp_path / "m.yaml")
    assert info.image == tmp_path / "my map.png"
    assert (info.resolution_m, info.origin_x_m, info.origin_y_m) == (0.1, -1.5, 2.0)
    assert (info.negate, info.occupied_thresh, info.free_thresh) == (False, 0.65, 0.196)
    world = load_world(str(tmp_path / "m.yaml"))
    assert world.extent == pytest.approx((-1.5, 2.0, -0.5, 3.0))
    (tmp_path / "two.yaml").write_text('image: "my map.png"\nresolution: 0.1\norigin: [3, 4]\nnegate: 1\n')
    info = read_map_yaml(tmp_path / "two.yaml")
    assert (info.origin_x_m, info.origin_y_m, info.negate) == (3.0, 4.0, True)


def test_unknown_world_is_a_world_error() -> None:
    with pytest.raises(WorldError, match="unknown world"):
        load_world("atlantis")


def test_start_poses_are_free_with_clearance() -> None:
    for name in ("warehouse_mini", "warehouse_small", "warehouse_large", "bookstore", "depot"):
        world = load_world(name)
        starts = start_poses(name)
        assert len(starts) == 5 and world.starts == tuple(starts)
        for x, y, _ in starts:
            assert world.clearance_m(x, y) >= 0.45
    assert start_poses("aws_small_warehouse_slam") == []


def test_cell_of_and_cell_center_round_trip() -> None:
    world = world_from_grid(np.zeros((10, 20), bool), resolution_m=0.1, origin=(-1.0, 2.0))
    assert world.cell_of(-0.95, 2.95) == (0, 0)
    assert world.cell_center(9, 19) == pytest.approx((0.95, 2.05))
    assert world.is_free(0.0, 2.5) and not world.is_free(1.5, 2.5)


def test_boundary_segments_are_exact_cell_edges() -> None:
    solid = np.zeros((5, 5), bool)
    solid[2, 3] = True
    segs, _ = boundary_segments(solid, res=1.0, origin=(0.0, 0.0))
    # The outer frame (4 runs) plus the 4 sides of the single solid cell.
    assert len(segs) == 8
    cell = {tuple(np.round(s, 9)) for s in segs if max(s[0], s[2]) <= 4.0 and min(s[0], s[2]) >= 3.0
            and 2.0 <= min(s[1], s[3]) and max(s[1], s[3]) <= 3.0}
    assert cell == {(3.0, 2.0, 3.0, 3.0), (4.0, 2.0, 4.0, 3.0), (3.0, 3.0, 4.0, 3.0), (3.0, 2.0, 4.0, 2.0)}
    lengths = sorted(math.hypot(s[2] - s[0], s[3] - s[1]) for s in segs)
    assert lengths == [1.0, 1.0, 1.0, 1.0, 5.0, 5.0, 5.0, 5.0]


@pytest.mark.parametrize("name", WORLD_NAMES)
def test_shipped_worlds_have_few_shapes(name: str) -> None:
    world = load_world(name)
    segs, _ = boundary_segments(world.solid, res=world.resolution_m, origin=(world.origin_x_m, world.origin_y_m))
    assert 4 <= len(segs) <= 3000


def test_slam_map_is_aligned_with_the_geometry_maps() -> None:
    slam = load_world("aws_small_warehouse_slam")
    assert (slam.origin_x_m, slam.origin_y_m) == (-6.90, -10.35)
    large = load_world("warehouse_large")
    # Most free cells of the SLAM map are free in the geometry map at the same world point.
    rows, cols = np.nonzero(slam.free)
    pts = [slam.cell_center(int(r), int(c)) for r, c in zip(rows[::50], cols[::50], strict=True)]
    assert np.mean([large.is_free(x, y) for x, y in pts]) > 0.9


@pytest.mark.parametrize("name", ["bookstore", "depot"])
def test_worlds_without_a_tall_band_render_the_low_band(name: str) -> None:
    from services.simulator.core import Simulator

    world = load_world(name)
    assert not (WORLDS_DIR / f"{name}_tall.yaml").exists()
    assert np.array_equal(world.tall_solid, world.solid)
    sim = Simulator.from_world(name, seed=0)
    assert sim.true_pose == world.starts[0]
    ranges = sim.scan_ranges()
    assert np.count_nonzero(ranges > 0) > 300
    images = sim.camera_images()
    assert len(images) == 3 and all(im.ndim == 3 and im.shape[2] == 3 for im in images)
    # Walls and shelves are drawn: the images are not one flat colour.
    assert all(float(im.std()) > 5.0 for im in images)


def _write_map(folder, name: str, solid: np.ndarray) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / f"{name}.pgm"), np.where(solid, 0, 254).astype(np.uint8))
    (folder / f"{name}.yaml").write_text(f"image: {name}.pgm\nresolution: 0.05\norigin: [1.0, 2.0, 0.0]\n")


def test_a_folder_with_one_map_loads_with_its_tall_band_and_starts(tmp_path) -> None:
    solid = np.zeros((60, 80), bool)
    solid[[0, -1], :] = True
    solid[:, [0, -1]] = True
    tall = solid.copy()
    tall[20:30, 20:30] = True
    _write_map(tmp_path, "room", solid)
    _write_map(tmp_path, "room_tall", tall)
    (tmp_path / "starts.toml").write_text("[room]\nstarts = [[2.0, 3.5, 0.5], [3.0, 3.5, -1.0]]\n")
    by_folder = load_world(str(tmp_path))
    by_yaml = load_world(str(tmp_path / "room.yaml"))
    for world in (by_folder, by_yaml):
        assert world.name == "room" and world.starts == ((2.0, 3.5, 0.5), (3.0, 3.5, -1.0))
        assert np.array_equal(world.tall_solid, tall) and np.array_equal(world.solid, solid)
        assert (world.origin_x_m, world.origin_y_m) == (1.0, 2.0)


def test_a_folder_must_hold_exactly_one_map(tmp_path) -> None:
    with pytest.raises(WorldError, match="exactly one map yaml"):
        load_world(str(tmp_path))
    _write_map(tmp_path, "a", np.zeros((10, 10), bool))
    _write_map(tmp_path, "b", np.zeros((10, 10), bool))
    with pytest.raises(WorldError, match="exactly one map yaml .*a.yaml, b.yaml"):
        load_world(str(tmp_path))


def test_a_map_without_starts_file_has_no_starts_and_a_bad_entry_is_an_error(tmp_path) -> None:
    _write_map(tmp_path, "room", np.zeros((10, 10), bool))
    assert load_world(str(tmp_path)).starts == ()
    (tmp_path / "starts.toml").write_text("[room]\nstarts = [[1.0]]\n")
    with pytest.raises(WorldError, match="starts must be"):
        load_world(str(tmp_path))
