"""``cogmap explore --robots K``: the fleet's composition, its flags' errors and the team's metrics."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from evaluation.explore import add_run_args, build_compose
from evaluation.fleet import (
    build_fleet_compose,
    check_fleet,
    fleet_service_sets,
    fleet_starts,
    parse_rigs,
)
from evaluation.fleet_report import TeamSample, team_metrics, time_to_coverage, write_team_report
from evaluation.preflight import check_services
from evaluation.report import RunRecord, TruthSample
from schemas.errors import ConfigError
from schemas.robot import RobotBody
from worlds.maps import load_world


def args(*flags: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_run_args(parser)
    return parser.parse_args(["--world", "warehouse_mini", *flags])


def test_the_fleet_composition_has_one_simulator_and_four_services_per_robot(tmp_path: Path) -> None:
    a = args("--robots", "3", "--rigs", "tb3,forward,lidar_only")
    single = build_compose(a, tmp_path, name="t")
    world = load_world("warehouse_mini")
    starts = fleet_starts(world, 3, 1)
    assert starts == [tuple(world.starts[i]) for i in (1, 2, 3)]
    bodies = parse_rigs(a.rigs, 3, single.robot or RobotBody())
    compose = build_fleet_compose(single, count=3, starts=starts, bodies=bodies, out=tmp_path)
    assert sorted(compose.services) == sorted(["simulator"] + [f"{k}_r{i}" for i in range(3) for k in
                                                               ("perception", "belief", "planner", "motion")])
    assert [compose.robot_of(f"planner_r{i}") for i in range(3)] == ["r0", "r1", "r2"]
    assert compose.bus_name_of("motion_r2") == "motion"
    fleet = compose.services["simulator"].params["fleet"]
    assert [r["body"]["rig"]["name"] for r in fleet] == ["tb3", "forward", "lidar_only"]
    assert compose.params_of("planner_r1")["team"] == {"enabled": True, "origin": list(starts[1])}
    assert compose.params_of("perception_r2")["body"]["rig"]["name"] == "lidar_only"
    sets = fleet_service_sets({"planner": ["--set", "team.novelty_discount=0"], "simulator": ["--set", "x=1"]}, 3)
    assert sets["planner_r2"] == ["--set", "team.novelty_discount=0"] and sets["simulator"] == ["--set", "x=1"]
    check_services(compose, {})


@pytest.mark.parametrize(("flags", "line"), [
    (("--robots", "0"), "--robots must be between 1 and 8, got 0"),
    (("--robots", "2", "--start", "1,1"), "--start is for one robot"),
    (("--robots", "2", "--planner", "frontier"), "--planner frontier"),
])
def test_flags_a_fleet_refuses_are_one_line(tmp_path: Path, flags: tuple[str, ...], line: str) -> None:
    a = args(*flags)
    with pytest.raises(ConfigError, match=line.replace("(", r"\(")):
        check_fleet(a, build_compose(a, tmp_path, name="t"))


def test_rigs_and_starts_must_fit_the_robots() -> None:
    with pytest.raises(ConfigError, match="--rigs names 1 rig for 2 robots"):
        parse_rigs("tb3", 2, RobotBody())
    with pytest.raises(ConfigError, match="no rig 'hexapod'"):
        parse_rigs("tb3,hexapod", 2, RobotBody())
    with pytest.raises(ConfigError, match="warehouse_mini has 5 start poses, one robot each"):
        fleet_starts(load_world("warehouse_mini"), 7, 0)


def record(rid: str, path: list[tuple[float, float]], coverage: float) -> RunRecord:
    truth = [TruthSample(k, 0.1 * k, x, y, 0.0, 0.5 * k, coverage * k / len(path), 1.0, 0.98)
             for k, (x, y) in enumerate(path, start=1)]
    return RunRecord(world="warehouse_mini", start_pose=(path[0][0], path[0][1], 0.0), truth=truth, steps=3,
                     finished="complete", parameters={"robot_id": rid, "rig": "tb3"})


def test_the_team_report_has_every_robot_and_the_team(tmp_path: Path) -> None:
    world = load_world("warehouse_mini")
    x0, y0 = world.starts[0][:2]
    x1, y1 = world.starts[1][:2]
    records = {"r0": record("r0", [(x0, y0), (x0 + 0.3, y0)], 0.5),
               "r1": record("r1", [(x1, y1), (x1, y1 + 0.3)], 0.4)}
    team = [TeamSample(1, 0.1, 0.5, 10.0, 1.0, 0.98), TeamSample(2, 0.2, 0.95, 20.0, 4.0, 0.98)]
    assert time_to_coverage(team, 0.9) == 0.2 and time_to_coverage(team, 0.99) is None
    metrics = team_metrics(records, team, collisions={"r0": 0, "r1": 1}, world=world, parameters={"seed": 0})
    assert metrics["robots"]["r1"]["robot_collisions"] == 1 and metrics["robot_collisions"] == 1
    assert metrics["overlap_fraction"] == 0.2 and metrics["team_coverage_of_ceiling"] == pytest.approx(0.9694, 1e-3)
    assert metrics["time_to_95_s"] == 0.2 and metrics["time_to_99_s"] is None  # of the ceiling, 0.98
    written = write_team_report(tmp_path, records, team, world, collisions={"r0": 0, "r1": 1}, parameters={})
    assert written["robot_count"] == 2
    for name in ("metrics.json", "team_coverage.csv", "map.png", "team_coverage.png", "r0/metrics.json",
                 "r1/map.png"):
        assert (tmp_path / name).is_file(), name
