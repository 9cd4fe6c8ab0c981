from __future__ import annotations

from pathlib import Path

import pytest

from services.simulator.config import SimulatorConfig
from services.simulator.core import Simulator
from worlds.errors import ScenarioError
from worlds.scenario import Scenario, load_scenario, parse_scenario

from .conftest import quiet_config

SCENARIOS = sorted((Path(__file__).resolve().parents[3] / "scenarios").glob("*.toml"))


def test_the_shipped_scenarios_are_there() -> None:
    names = {p.stem for p in SCENARIOS}
    assert {"moved_box", "invisible_obstacle", "drift", "kidnapped", "lidar_dropout"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenarios_load_and_run(path: Path) -> None:
    sim = Simulator.from_config(SimulatorConfig(scenario=str(path)))
    assert sim.world.name == (load_scenario(path).world or SimulatorConfig().world)  # no world: any map
    for _ in range(3):
        sim.step(0.1, 0.1)
    assert sim.truth_message().tick == 3


def test_drift_scenario_sets_five_percent() -> None:
    sim = Simulator.from_config(SimulatorConfig(scenario=str(SCENARIOS[0].parent / "drift.toml")))
    assert sim.config.odometry.scale_error == 0.05


@pytest.mark.parametrize(("text", "match"), [
    ("[[obstacles]]\nid = 'a'\npose = [0, 0, 0]\n", "exactly one of size_m or polygon"),
    ("[[obstacles]]\nid = 'a'\npose = [0, 0, 0]\nsize_m = [1, -1]\n", "size_m must be positive"),
    ("colour = 'red'\n", "colour"),
    ("[[faults.camera_blackout]]\nstart_s = 5\nend_s = 1\n", "must follow start_s"),
    ("[[teleports]]\nat_s = 1\n", "exactly one of pose or to_start"),
    ("[[teleports]]\npose = [0, 0, 0]\n", "exactly one of at_s, at_coverage or at_distance_m"),
    ("this is not toml", "not valid TOML"),
    ("[drift]\nscale_error = 0.9\n", "drift.scale_error"),
])
def test_bad_scenarios_give_clear_errors(text: str, match: str) -> None:
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(text, source="bad.toml")


def test_missing_scenario_file() -> None:
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario("/nonexistent/x.toml")


def test_obstacle_appears_moves_and_disappears(room4x3) -> None:
    scenario = parse_scenario("""
[[obstacles]]
id = "box"
size_m = [0.2, 0.2]
pose = [2.0, 1.0, 0.0]
appear_s = 0.2
disappear_s = 0.6
[[obstacles.moves]]
at_s = 0.4
pose = [3.0, 1.0, 0.0]
""")
    sim = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.0, 0.0))
    seen = []
    for _ in range(7):
        seen.append(round(float(sim.scan_ranges()[0]), 4))
        sim.step(0.0, 0.0)
    assert seen == [3.1, 3.1, 0.9, 0.9, 1.9, 1.9, 3.1]


def test_kidnapping_teleports_without_odometry(room4x3) -> None:
    scenario = Scenario.model_validate({"teleports": [{"at_s": 0.3, "pose": [3.0, 2.5, 1.0]}]})
    sim = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.0, 0.0))
    for _ in range(3):
        sim.step(0.0, 0.0)
    assert sim.true_pose == pytest.approx((3.0, 2.5, 1.0))
    assert sim.odom_pose == (0.0, 0.0, 0.0)


def test_a_kidnapping_at_a_coverage_back_to_the_start_fires_once(room4x3) -> None:
    scenario = Scenario.model_validate({"teleports": [{"at_coverage": 0.05, "to_start": True,
                                                       "offset": [0.5, 0.0, 1.5]}]})
    sim = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.0, 0.0))
    sim.teleport(3.0, 2.0, 0.0)
    sim.step(0.0, 0.0)
    assert sim.true_pose == pytest.approx((1.5, 1.0, 1.5)), "carried back next to the start, turned"
    assert sim.teleports_fired == {0}
    sim.teleport(3.0, 2.0, 0.0)
    sim.step(0.0, 0.0)
    assert sim.true_pose[:2] == pytest.approx((3.0, 2.0)), "only once"
    restored = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.0, 0.0))
    restored.restore(sim.state())
    assert restored.teleports_fired == {0}


def test_dropout_interval(room4x3) -> None:
    scenario = parse_scenario("[faults]\nlidar_dropout_fraction = 0.0\n"
                              "[[faults.lidar_dropout]]\nstart_s = 0.1\nend_s = 0.2\nfraction = 1.0\n")
    sim = Simulator(room4x3, quiet_config(), scenario=scenario, start=(1.0, 1.0, 0.0))
    zeros = []
    for _ in range(3):
        zeros.append(int((sim.scan_ranges() == 0).sum()))
        sim.step(0.0, 0.0)
    assert zeros == [0, 360, 0]


def test_the_scenario_world_wins_over_the_configured_one() -> None:
    path = SCENARIOS[0].parent / "moved_box.toml"
    sim = Simulator.from_config(SimulatorConfig(world="warehouse_large", scenario=str(path)))
    assert sim.world.name == "warehouse_mini"
    assert sim.true_pose[:2] == pytest.approx((1.53, 4.72))
