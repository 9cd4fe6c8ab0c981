"""The coverage measure: the area reachable from the start, what the lidar saw of it, and its ceiling."""

from __future__ import annotations

import numpy as np
import pytest

from services.simulator import checkpoint
from services.simulator.adapter import build
from services.simulator.core import Simulator
from services.simulator.coverage import Coverage, ceiling_key
from tests.unit.simulator.conftest import RES, quiet_config, room
from worlds.maps import world_from_grid
from worlds.reachability import reachable_from, world_reach
from worlds.visibility import CeilingBuilder, StaticScene, lattice

RADIUS_M = 0.22


def boxed_room():
    """A 4 m x 3 m room with a sealed 1 m x 1 m free box inside a solid block in its middle."""
    solid = room(80, 60)
    solid[22:44, 30:52] = True  # a 1.1 m x 1.1 m solid block...
    solid[24:42, 32:50] = False  # ...hollow inside: 0.81 m² of free cells no robot reaches
    return world_from_grid(solid, resolution_m=RES, name="boxed")


def test_an_enclosed_free_box_counts_for_nothing() -> None:
    world = boxed_room()
    reach = world_reach(world, 0.6, 0.6, RADIUS_M)
    assert not reach.area[24:42, 32:50].any()
    # all of the room but the box (and the room's and the block's very corners, where no disc reaches)
    assert reach.area_m2 == pytest.approx(world.free_area_m2 - 18 * 18 * RES**2, abs=0.1)
    assert reach.area_m2 < world.free_area_m2 - 18 * 18 * RES**2
    sim = Simulator(world, quiet_config(), start=(0.6, 0.6, 0.0))
    for yaw in np.linspace(0.0, 6.0, 6):  # look around from two opposite corners
        sim.teleport(0.6, 0.6, yaw)
        sim.teleport(3.6, 2.6, yaw)
    truth = sim.truth_message()
    assert truth.reachable_area_m2 == pytest.approx(reach.area_m2)
    assert truth.free_area_m2 > truth.reachable_area_m2
    assert truth.coverage_fraction == pytest.approx(1.0)  # the box neither counts nor holds it back


def test_free_space_beyond_a_gap_the_robot_cannot_pass_is_not_reachable() -> None:
    solid = room(80, 40)
    solid[:, 40:42] = True
    solid[20:27, 40:42] = False  # a 0.35 m gap: the lidar sees through, a 0.44 m disc does not pass
    reach = reachable_from(solid, (10, 10), RADIUS_M, resolution_m=RES)
    assert reach.area[:, :40].any() and not reach.area[:, 43:].any()
    # a start against a wall grows from the nearest cell where the disc fits
    against = reachable_from(solid, (2, 2), RADIUS_M, resolution_m=RES)
    assert np.array_equal(against.area, reach.area)


def test_the_ceiling_of_an_open_room_is_everything() -> None:
    world = boxed_room()
    reach = world_reach(world, 0.6, 0.6, RADIUS_M)
    builder = CeilingBuilder(world, reach, spacing_m=0.5)
    assert not builder.done and builder.advance(3) is False and builder.next_index == 3
    builder.advance()
    assert builder.done
    assert np.count_nonzero(builder.mask()) == np.count_nonzero(reach.area)


def test_a_region_no_reachable_point_sees_keeps_the_ceiling_below_one_and_coverage_under_it() -> None:
    # A lidar of 0.3 m on a 1 m lattice sees discs around the lattice points only: the rest of the
    # room is a region no lattice scan sees.
    world = world_from_grid(room(80, 60), resolution_m=RES, name="room")
    config = quiet_config(lidar={"range_max_m": 0.3, "range_min_m": 0.05, "noise_std_m": 0.0},
                          ceiling_spacing_m=1.0)
    sim = Simulator(world, config, start=(0.45, 0.45, 0.0))
    builder = sim.ceiling_builder()
    assert builder is not None
    builder.advance()
    sim.set_ceiling(builder.mask())
    before = sim.truth_message()
    assert before.coverage_ceiling is not None and before.coverage_ceiling < 0.5
    assert before.coverage_fraction <= before.coverage_ceiling
    # the robot looks from between the lattice points: what it sees there raises the ceiling with it
    for x in np.arange(0.4, 3.8, 0.23):
        sim.teleport(float(x), 1.37, 0.0)
        truth = sim.truth_message()
        assert truth.coverage_fraction <= truth.coverage_ceiling + 1e-12
    assert sim.truth_message().coverage_ceiling > before.coverage_ceiling


def test_lattice_keeps_one_centre_per_block_nearest_its_middle() -> None:
    centres = np.zeros((10, 10), bool)
    centres[0, 0] = centres[1, 1] = centres[2, 2] = True  # one block of 4x4: (1, 1) and (2, 2) tie; row-major wins
    centres[9, 9] = True  # a block with a single centre still gets it
    points = lattice(centres, 4)
    assert [tuple(p) for p in points] == [(1, 1), (9, 9)]


def test_static_scene_ranges_match_the_simulators_lidar() -> None:
    world = boxed_room()
    sim = Simulator(world, quiet_config(), start=(0.6, 0.6, 0.3))
    scene = StaticScene(world)
    np.testing.assert_allclose(scene.ranges(0.6, 0.6, 0.3), sim.true_ranges())


def test_the_ceiling_key_names_the_world_and_the_reachable_component() -> None:
    solid = room(80, 40)
    solid[:, 40:42] = True  # two rooms with no way between them
    world = world_from_grid(solid, resolution_m=RES, name="two")
    left, right = world_reach(world, 0.6, 0.6, RADIUS_M), world_reach(world, 3.6, 0.6, RADIUS_M)
    other_start = world_reach(world, 1.2, 1.5, RADIUS_M)
    args = {"spacing_m": 0.5, "beam_count": 360, "range_max_m": 12.0}
    assert ceiling_key(world, left, **args) == ceiling_key(world, other_start, **args)
    assert ceiling_key(world, left, **args) != ceiling_key(world, right, **args)
    assert ceiling_key(world, left, **args) != ceiling_key(world, left, **{**args, "spacing_m": 0.25})


def test_coverage_window_counts_equal_a_full_recount() -> None:
    world = boxed_room()
    cov = Coverage(world, 12.0, start_xy_m=(0.6, 0.6), radius_m=RADIUS_M)
    scene = StaticScene(world)
    for x, y in ((0.6, 0.6), (3.5, 2.5), (2.0, 0.4)):
        cov.add_scan(x, y, scene.angles_rad, scene.ranges(x, y))
    counted = cov.covered_cells
    cov.load(cov.seen.copy())
    assert cov.covered_cells == counted


def test_the_adapter_computes_keeps_and_reloads_the_ceiling(tmp_path) -> None:
    config = quiet_config(world="warehouse_mini", ceiling_cache_dir=str(tmp_path / "cache"),
                          state_dir=str(tmp_path / "state"), ceiling_spacing_m=1.0)
    _, adapter = build(config, None)  # type: ignore[arg-type]
    assert adapter.sim.truth_message().coverage_ceiling is None
    for _ in range(200):
        adapter.on_idle(0.0)
        if adapter.sim.truth_message().coverage_ceiling is not None:
            break
    ceiling = adapter.sim.truth_message().coverage_ceiling
    assert ceiling is not None and ceiling > 0.99
    key = adapter.sim.ceiling_key()
    assert key is not None
    assert checkpoint.ceiling_path(tmp_path / "cache", key).is_file()
    assert checkpoint.ceiling_path(tmp_path / "state", key).is_file()
    # another run of the same world and start loads it at once
    _, again = build(config.model_copy(update={"state_dir": str(tmp_path / "state2")}), None)  # type: ignore[arg-type]
    assert again.sim.truth_message().coverage_ceiling == pytest.approx(ceiling)
