"""Suite files and the cache of generated worlds (``benchmarks/suite.py``)."""

from __future__ import annotations

import pytest

from benchmarks.suite import PLANNERS, RunLimits, adhoc_suite, load_suite, materialise, parse_suite, prepare
from schemas.errors import ConfigError
from worlds.maps import WORLD_NAMES, load_world

SMALL = """
planners = ["frontier", "oracle"]
starts = 2
[limits]
max_distance_m = 90.0
[[worlds]]
name = "warehouse_mini"
[[worlds]]
name = "aws_small_warehouse_slam"
poses = [[1.38, -5.43, 1.48]]
limits = { max_distance_m = 300.0 }
[[worlds]]
generate = { kind = "house", area_m2 = 25, seed = 3 }
starts = 1
"""


def test_a_suite_file_parses_with_its_worlds_limits_and_starts() -> None:
    suite = parse_suite(SMALL)
    assert suite.planners == ["frontier", "oracle"] and suite.starts == 2
    assert [w.label for w in suite.worlds] == ["warehouse_mini", "aws_small_warehouse_slam", "house_25_s3"]
    assert suite.worlds[1].limits.over(suite.limits).max_distance_m == 300.0
    assert suite.worlds[0].limits.over(suite.limits) == RunLimits(max_distance_m=90.0)


@pytest.mark.parametrize(("text", "says"), [
    ('[[worlds]]\nname = "nowhere"', "no shipped world 'nowhere'"),
    ('[[worlds]]\nname = "warehouse_mini"\ngenerate = { kind = "house", area_m2 = 30 }', "either a name"),
    ("[[worlds]]\n", "either a name"),
    ('[[worlds]]\ngenerate = { kind = "castle", area_m2 = 30 }', "worlds.0.generate.kind"),
    ('[[worlds]]\ngenerate = { kind = "house", area_m2 = 5 }', "worlds.0.generate.area_m2"),
    ('planners = ["aif", "astar"]\n[[worlds]]\nname = "depot"', "planners.1"),
    ('starts = 9\n[[worlds]]\nname = "depot"', "starts"),
    ('[[worlds]]\nname = "depot"\n[[worlds]]\nname = "depot"', "worlds listed twice: depot"),
    ('[[worlds]]\nname = "depot"\ncolour = "red"', "colour"),
    ("worlds = [", "not valid TOML"),
    ("", "worlds"),
])
def test_a_bad_suite_is_one_line_that_names_the_problem(text: str, says: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_suite(text, source="bad.toml")
    message = str(info.value)
    assert says in message and "\n" not in message and message.startswith("bad.toml")


def test_the_shipped_dev_suite_runs_every_shipped_world_and_each_kind_in_several_sizes() -> None:
    suite = load_suite("dev")
    names = {w.name for w in suite.worlds if w.name}
    assert names == set(WORLD_NAMES)
    generated = [w.generate for w in suite.worlds if w.generate is not None]
    assert {g.kind for g in generated} == {"office", "house", "warehouse"}
    assert all(len({g.area_m2 for g in generated if g.kind == kind}) >= 3 for kind in ("office", "house", "warehouse"))
    assert set(suite.planners) == set(PLANNERS)
    with pytest.raises(ConfigError, match="no suite 'nope'"):
        load_suite("nope")


def test_generated_worlds_are_written_once_and_load_back(tmp_path) -> None:
    entry = parse_suite(SMALL).worlds[2]
    folder = materialise(entry, tmp_path)
    assert folder == tmp_path / "worlds" / "house_25_s3"
    files = sorted(p.name for p in folder.iterdir())
    assert "house_25_s3.yaml" in files and "starts.toml" in files
    stamps = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    assert materialise(entry, tmp_path) == folder
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == stamps  # same bytes: not rewritten
    (folder / "house_25_s3.pgm").write_bytes(b"P5\n1 1\n255\n\x00")  # a damaged cache is repaired
    materialise(entry, tmp_path)
    world = load_world(str(folder))
    assert world.name == "house_25_s3" and len(world.starts) == 5


def test_prepare_chooses_starts_poses_and_limits(tmp_path) -> None:
    runs = prepare(parse_suite(SMALL), tmp_path)
    mini, slam, house = runs
    assert len(mini.poses) == 2 and mini.poses[0] == load_world("warehouse_mini").starts[0]
    assert slam.poses == ((1.38, -5.43, 1.48),)  # the suite's poses
    assert len(house.poses) == 1 and house.generated and house.world.endswith("house_25_s3")
    assert house.limits.max_distance_m == 90.0
    assert [len(r.poses) for r in prepare(parse_suite(SMALL), tmp_path, starts=1)] == [1, 1, 1]


def test_adhoc_suites_check_their_worlds_and_planners() -> None:
    suite = adhoc_suite(["warehouse_mini", "depot"], starts=3, planners=["aif"])
    assert [w.label for w in suite.worlds] == ["warehouse_mini", "depot"] and suite.starts == 3
    with pytest.raises(ConfigError, match="no shipped world 'mars'"):
        adhoc_suite(["mars"], starts=1, planners=["aif"])
