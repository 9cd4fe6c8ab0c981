"""The world generator: determinism, area, passable doors, start poses, bands, files, simulator, CLI.

Reachability is measured here independently of the generator (scipy's exact distance transform): a
cell is a possible robot centre for a disc of radius r when every solid cell centre is at least
``r / resolution + 0.5`` cells away (its edge at least r away).
"""

from __future__ import annotations

import functools
import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from services.simulator.core import Simulator
from worlds.canvas import Box
from worlds.errors import GenerationError
from worlds.generate import AREA_TOLERANCE, KINDS, GeneratedWorld, generate_world
from worlds.maps import load_world
from worlds.save import world_files

ROBOT_M = 0.22
SPARE_M = 0.04
POCKET_MAX_M2 = 0.5
SIZES = (20.0, 150.0, 2000.0)
REPO = Path(__file__).resolve().parents[3]


@functools.cache
def world(kind: str, area_m2: float, seed: int = 1) -> GeneratedWorld:
    return generate_world(kind, area_m2, seed)


def centres(w: GeneratedWorld, radius_m: float) -> np.ndarray:
    distance = ndimage.distance_transform_edt(~w.solid)
    return distance >= radius_m / w.resolution_m + 0.5


def cell(w: GeneratedWorld, x: float, y: float) -> tuple[int, int]:
    return w.solid.shape[0] - 1 - math.floor(y / w.resolution_m), math.floor(x / w.resolution_m)


def window(w: GeneratedWorld, box: Box) -> tuple[slice, slice]:
    res, rows = w.resolution_m, w.solid.shape[0]
    return (slice(max(rows - math.ceil(box.y1 / res), 0), rows - math.floor(box.y0 / res)),
            slice(max(math.floor(box.x0 / res), 0), math.ceil(box.x1 / res)))


def save(w: GeneratedWorld, folder: Path) -> dict[str, bytes]:
    files = world_files(w.name, solid=w.solid, tall_solid=w.tall_solid, resolution_m=w.resolution_m,
                        starts=w.starts, objects=w.objects, note="test")
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return files


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("area", SIZES)
def test_reachable_area_is_within_tolerance(kind: str, area: float) -> None:
    w = world(kind, area)
    fits = centres(w, ROBOT_M)
    labels, _ = ndimage.label(fits, structure=np.ones((3, 3)))
    main = labels == labels[cell(w, *w.starts[0][:2])]
    covered = (ndimage.distance_transform_edt(~main) <= ROBOT_M / w.resolution_m) & ~w.solid
    reach_m2 = float(covered.sum()) * w.resolution_m**2
    assert reach_m2 == pytest.approx(w.reachable_area_m2, rel=1e-9)
    assert abs(reach_m2 / area - 1.0) <= AREA_TOLERANCE
    # Everything free is reachable or a sliver the lidar sees: no more than a few per cent.
    assert reach_m2 <= w.free_area_m2 <= 1.1 * reach_m2


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("area", SIZES)
def test_every_room_is_reachable_through_its_doors(kind: str, area: float) -> None:
    w = world(kind, area)
    fits = centres(w, ROBOT_M + SPARE_M)
    labels, count = ndimage.label(fits, structure=np.ones((3, 3)))
    main = labels[cell(w, *w.starts[0][:2])]
    assert main > 0
    for space in w.spaces:
        assert np.any(labels[window(w, space.box)] == main), f"{space.kind} at {space.box} is cut off"
    # Apart from the main area, only small pockets (a desk's knee space behind its chair).
    sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:] * w.resolution_m**2
    assert np.sort(sizes)[:-1].max(initial=0.0) <= POCKET_MAX_M2
    assert sizes[main - 1] == sizes.max()


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("area", SIZES)
def test_starts_are_clear_reachable_and_spread(kind: str, area: float) -> None:
    w = world(kind, area)
    assert len(w.starts) == 5
    clearance = ndimage.distance_transform_edt(~w.solid) * w.resolution_m - w.resolution_m / 2
    labels, _ = ndimage.label(centres(w, ROBOT_M + SPARE_M), structure=np.ones((3, 3)))
    main = labels[cell(w, *w.starts[0][:2])]
    for x, y, yaw in w.starts:
        assert clearance[cell(w, x, y)] >= 0.5 - 1e-9
        assert labels[cell(w, x, y)] == main
        assert -math.pi <= yaw <= math.pi
    xy = np.array([s[:2] for s in w.starts])
    gaps = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))[np.triu_indices(5, 1)]
    assert gaps.min() >= 1.0


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("area", SIZES)
def test_tall_band_contains_the_low_band(kind: str, area: float) -> None:
    w = world(kind, area)
    assert w.tall_solid.shape == w.solid.shape
    assert np.all(w.tall_solid[w.solid])
    # The image border is solid all round.
    assert w.solid[[0, -1], :].all() and w.solid[:, [0, -1]].all()


@pytest.mark.parametrize("kind", KINDS)
def test_many_small_worlds_fit_their_area_and_join_their_rooms(kind: str) -> None:
    for seed in range(10):
        w = generate_world(kind, 50, seed)
        assert abs(w.reachable_area_m2 / 50 - 1.0) <= AREA_TOLERANCE
        labels, _ = ndimage.label(centres(w, ROBOT_M + SPARE_M), structure=np.ones((3, 3)))
        main = labels[cell(w, *w.starts[0][:2])]
        assert all(np.any(labels[window(w, s.box)] == main) for s in w.spaces), w.name
        assert all(labels[cell(w, x, y)] == main for x, y, _ in w.starts), w.name


@pytest.mark.parametrize("kind", KINDS)
def test_same_arguments_write_the_same_bytes(kind: str, tmp_path: Path) -> None:
    first = save(generate_world(kind, 150, 7), tmp_path / "a")
    second = save(generate_world(kind, 150, 7), tmp_path / "b")
    assert first == second
    assert set(first) == {f"{kind}_150_s7.pgm", f"{kind}_150_s7.yaml", f"{kind}_150_s7_tall.pgm",
                          f"{kind}_150_s7_tall.yaml", "starts.toml", f"{kind}_150_s7_objects.json"}
    assert first[f"{kind}_150_s7.pgm"].startswith(b"P5\n")
    assert set(np.unique(np.frombuffer(first[f"{kind}_150_s7.pgm"][-1000:], np.uint8))) <= {0, 254}


def test_a_large_world_is_deterministic_too() -> None:
    again = generate_world("office", 2000, 1)
    assert np.array_equal(again.solid, world("office", 2000).solid)
    assert np.array_equal(again.tall_solid, world("office", 2000).tall_solid)
    assert again.starts == world("office", 2000).starts


@pytest.mark.parametrize("kind", KINDS)
def test_other_seeds_give_other_buildings(kind: str) -> None:
    layouts = [world(kind, 150, seed) for seed in (1, 2, 3, 4)]
    assert len({(w.solid.shape, w.solid.tobytes()) for w in layouts}) == 4
    # Not scaled copies: the rooms or the furniture (racks, pallets...) change with the seed.
    plans = {(tuple(sorted(s.kind for s in w.spaces)), tuple(sorted(Counter(o["kind"] for o in w.objects).items())))
             for w in layouts}
    assert len(plans) >= 3


def test_topologies_vary_loops_and_dead_ends() -> None:
    offices = [world("office", 400, seed) for seed in range(4)]
    assert len({w.loops > 0 for w in offices}) == 2 or len({w.loops for w in offices}) >= 2
    houses = [world("house", 400, seed) for seed in range(4)]
    assert len({w.loops for w in houses}) >= 2


def test_offices_have_desks_a_low_robot_drives_under() -> None:
    w = world("office", 150)
    desks = [o for o in w.objects if o["kind"] == "desk"]
    chairs = [o for o in w.objects if o["kind"] == "chair"]
    assert len(desks) >= 4 and len(chairs) >= 2
    for desk in desks:
        assert w.tall_solid[window(w, _box(desk).inset(0.1))].mean() > 0.95
    low_share = np.mean([w.solid[window(w, _box(o))].mean() for o in desks])
    assert low_share < 0.6


def test_warehouse_racks_are_solid_only_in_the_tall_band() -> None:
    w = world("warehouse", 2000)
    racks = [o for o in w.objects if o["kind"] == "rack"]
    assert len(racks) >= 10
    tall = np.mean([w.tall_solid[window(w, _box(o))].mean() for o in racks])
    low = np.mean([w.solid[window(w, _box(o))].mean() for o in racks])
    assert tall > 0.95 and low < 0.25


def test_houses_have_rooms_of_eight_to_twenty_five_square_metres() -> None:
    w = world("house", 150)
    rooms = [s for s in w.spaces if s.kind != "corridor"]
    assert len(rooms) >= 4
    # Interiors lose the walls' thickness, so a little below 8 m² is allowed.
    assert all(6.5 <= s.box.area <= 26.0 for s in rooms)
    assert {"living", "bedroom", "kitchen", "bathroom"} <= {s.kind for s in rooms}


@pytest.mark.parametrize("kind", KINDS)
def test_files_load_and_the_simulator_scans_in_them(kind: str, tmp_path: Path) -> None:
    w = world(kind, 150)
    save(w, tmp_path)
    by_folder = load_world(str(tmp_path))
    by_yaml = load_world(str(tmp_path / f"{w.name}.yaml"))
    for loaded in (by_folder, by_yaml):
        assert loaded.name == w.name
        assert loaded.starts == w.starts
        assert np.array_equal(loaded.solid, w.solid) and np.array_equal(loaded.tall_solid, w.tall_solid)
    assert by_folder.free_area_m2 == pytest.approx(w.free_area_m2)
    # Each listed object has its own look in the cameras.
    assert len(by_folder.appearances) > len(w.objects) // 2
    sim = Simulator(by_folder, seed=0)
    assert sim.true_pose == w.starts[0]
    ranges = sim.scan_ranges()
    assert np.count_nonzero(ranges > 0) >= 300
    sim.step(0.2, 0.0)
    assert sim.tick == 1 and sim.contacts == 0
    images = sim.camera_images()
    assert all(im.ndim == 3 and float(im.std()) > 3.0 for im in images)


@pytest.mark.parametrize(("kind", "area", "seed", "match"), [
    ("office", 19.9, 0, "area must be between 20 and 2000"),
    ("house", 2000.5, 0, "area must be between 20 and 2000"),
    ("warehouse", float("nan"), 0, "area must be between"),
    ("castle", 100.0, 0, "kind must be one of office, house, warehouse"),
    ("office", 100.0, -1, "seed must be >= 0"),
])
def test_bad_arguments_are_generation_errors(kind: str, area: float, seed: int, match: str) -> None:
    with pytest.raises(GenerationError, match=match):
        generate_world(kind, area, seed)


def _cogmap(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cli.main", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=60, check=False)


@pytest.mark.timeout(90)
def test_cli_generates_and_shows_a_world(tmp_path: Path) -> None:
    out = tmp_path / "house"
    done = _cogmap("world", "generate", "--kind", "house", "--area-m2", "40", "--seed", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "house_40_s2.yaml" in done.stdout
    assert sorted(p.name for p in out.iterdir()) == ["house_40_s2.pgm", "house_40_s2.yaml", "house_40_s2_objects.json",
                                                     "house_40_s2_tall.pgm", "house_40_s2_tall.yaml", "starts.toml"]
    assert load_world(str(out)).starts == generate_world("house", 40, 2).starts
    shown = _cogmap("world", "show", str(out), "--out", str(tmp_path / "house.png"))
    assert shown.returncode == 0, shown.stderr
    assert (tmp_path / "house.png").stat().st_size > 1000


@pytest.mark.timeout(90)
def test_cli_bad_argument_is_one_line_and_exit_2(tmp_path: Path) -> None:
    done = _cogmap("world", "generate", "--kind", "office", "--area-m2", "5000", "--seed", "1", "--out", str(tmp_path))
    assert done.returncode == 2
    assert done.stderr == "cogmap world generate: error: --area-m2 must be between 20 and 2000\n"
    assert not list(tmp_path.iterdir())


def _box(obj: dict) -> Box:
    (x0, y0), (x1, y1) = obj["hull"][0], obj["hull"][2]
    return Box(x0, y0, x1, y1)
