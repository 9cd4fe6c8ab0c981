"""Several robots in one world (``services.simulator.fleet``): they see and meet each other, one clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.simulator.errors import PoseError
from services.simulator.fleet import Fleet, FleetMember
from worlds.maps import World

from .conftest import quiet_config, room_world


def two_robots(world: World, a=(1.0, 1.6, 0.0), b=(3.0, 1.6, math.pi)) -> Fleet:
    config = quiet_config()
    return Fleet(world, [FleetMember("r0", config, a), FleetMember("r1", config, b)], seed=3)


def test_each_robot_sees_the_other_in_its_lidar() -> None:
    fleet = two_robots(room_world(80, 60))
    for rid, wall_m in (("r0", 0.9), ("r1", 1.1)):
        ranges = fleet.sims[rid].scan_ranges()
        ahead = float(ranges[0])  # beam 0 looks along the robot's heading: at the other robot
        assert ahead == pytest.approx(2.0 - 0.22, abs=0.01)
        behind = float(ranges[180])  # and behind it, the wall
        assert behind == pytest.approx(wall_m, abs=0.02)
    assert fleet.sims["r0"].truth_message().team_covered_m2 is not None


def test_a_robot_alone_sees_through_where_a_fleet_member_would_stand() -> None:
    fleet = two_robots(room_world(80, 60))
    solo = Fleet(room_world(80, 60), [FleetMember("r0", quiet_config(), (1.0, 1.6, 0.0))], seed=3)
    assert float(solo.sims["r0"].scan_ranges()[0]) == pytest.approx(3.1, abs=0.02)
    assert float(fleet.sims["r0"].scan_ranges()[0]) < 2.0


def test_the_world_steps_when_every_robot_holding_the_clock_has_sent_its_command() -> None:
    fleet = two_robots(room_world(80, 60))
    assert not fleet.submit("r0", 0, 0.2, 0.0)
    assert fleet.tick == 0 and fleet.holding() == ["r1"]
    assert not fleet.submit("r1", 5, 0.2, 0.0)  # a command for another tick is ignored
    assert fleet.submit("r1", 0, 0.2, 0.0)
    assert fleet.tick == 1 and all(s.tick == 1 for s in fleet.sims.values())
    fleet.park("r1")
    assert fleet.submit("r0", 1, 0.2, 0.0)  # a parked robot does not hold the others up
    assert fleet.tick == 2
    assert not fleet.park("r0")  # nobody drives: time stands still
    assert fleet.tick == 2


def test_collisions_between_robots_are_counted_and_bodies_never_overlap() -> None:
    fleet = two_robots(room_world(80, 60))
    fleet.park("r1")
    for tick in range(120):  # r0 drives at r1 for 12 s (3 m at 0.26 m/s, the gap is 1.56 m)
        fleet.submit("r0", tick, 0.26, 0.0)
        a, b = fleet.sims["r0"].true_pose, fleet.sims["r1"].true_pose
        assert math.hypot(a[0] - b[0], a[1] - b[1]) >= 0.44 - 1e-3
    r0 = fleet.sims["r0"].truth_message()
    assert r0.robot_collisions == 1 and r0.robot_contacts > 10
    assert fleet.sims["r1"].truth_message().robot_collisions == 0  # r1 stood still: it was hit


def test_team_coverage_is_the_union_and_overlap_what_both_saw() -> None:
    world = room_world(200, 40)  # 10 m x 2 m
    a, b = (1.0, 1.0, 0.0), (9.0, 1.0, math.pi)
    fleet = two_robots(world, a, b)
    truth = [fleet.sims[r].truth_message() for r in ("r0", "r1")]
    team = truth[0].team_covered_m2
    assert team == truth[1].team_covered_m2
    assert team is not None and truth[0].overlap_m2 is not None
    assert team == pytest.approx(truth[0].covered_m2 + truth[1].covered_m2 - truth[0].overlap_m2, abs=1e-6)
    assert truth[0].overlap_m2 > 0  # a 12 m lidar in a 10 m room: both see the middle
    assert truth[0].team_coverage_fraction == pytest.approx(team / truth[0].reachable_area_m2)


def test_same_seed_same_run() -> None:
    def run() -> list[float]:
        fleet = two_robots(room_world(80, 60))
        rng = np.random.default_rng(0)
        for tick in range(30):
            fleet.submit("r1", tick, float(rng.uniform(0, 0.26)), float(rng.uniform(-1, 1)))
            fleet.submit("r0", tick, float(rng.uniform(0, 0.26)), float(rng.uniform(-1, 1)))
        return [*fleet.sims["r0"].true_pose, *fleet.sims["r1"].scan_ranges().tolist()]

    assert run() == run()


def test_robots_may_not_start_on_each_other() -> None:
    with pytest.raises(PoseError, match="closer than their radii"):
        two_robots(room_world(80, 60), (1.0, 1.6, 0.0), (1.2, 1.6, 0.0))


def test_cameras_see_the_other_robot() -> None:
    fleet = two_robots(room_world(80, 60))
    solo = Fleet(room_world(80, 60), [FleetMember("r0", quiet_config(), (1.0, 1.6, 0.0))], seed=3)
    with_robot = fleet.camera_frames("r0").cameras[0].image.data
    alone = solo.camera_frames("r0").cameras[0].image.data
    assert with_robot != alone


def test_a_parked_robot_standing_still_is_never_carried_back() -> None:
    from services.simulator.config import InterventionConfig

    config = quiet_config(interventions=InterventionConfig(enabled=True, no_progress_s=2.0))
    fleet = Fleet(room_world(80, 60), [FleetMember("r0", config, (1.0, 0.8, 0.0)),
                                       FleetMember("r1", config, (3.0, 2.4, 0.0))], seed=1)
    fleet.park("r1")
    for tick in range(100):  # 10 s: r0 turns in place (no progress: carried back), r1 is done
        fleet.submit("r0", tick, 0.0, 0.5)
    assert fleet.sims["r0"].interventions >= 1
    assert fleet.sims["r1"].interventions == 0
