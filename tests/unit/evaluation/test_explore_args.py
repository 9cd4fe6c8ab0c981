import argparse
from pathlib import Path

import cv2
import numpy as np
import pytest

from evaluation.explore import add_run_args, build_compose
from schemas.errors import ConfigError


def _args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_run_args(parser)
    return parser.parse_args(argv)


def _write_map(folder: Path, name: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / f"{name}.pgm"), np.full((20, 20), 254, np.uint8))
    (folder / f"{name}.yaml").write_text(f"image: {name}.pgm\nresolution: 0.05\n")


def test_map_folder_resolves_to_its_yaml(tmp_path) -> None:
    _write_map(tmp_path / "w", "room")
    _write_map(tmp_path / "w", "room_tall")
    compose = build_compose(_args(["--map", str(tmp_path / "w")]), tmp_path / "out", name="t")
    assert compose.services["simulator"].params["world"] == str((tmp_path / "w" / "room.yaml").resolve())


def test_map_yaml_is_kept_and_a_bad_map_is_a_config_error(tmp_path) -> None:
    _write_map(tmp_path / "w", "room")
    compose = build_compose(_args(["--map", str(tmp_path / "w" / "room.yaml")]), tmp_path / "out", name="t")
    assert compose.services["simulator"].params["world"] == str((tmp_path / "w" / "room.yaml").resolve())
    with pytest.raises(ConfigError, match="no such file"):
        build_compose(_args(["--map", str(tmp_path / "nothing")]), tmp_path / "out", name="t")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="exactly one map"):
        build_compose(_args(["--map", str(tmp_path / "empty")]), tmp_path / "out", name="t")


def test_world_help_lists_every_shipped_world() -> None:
    parser = argparse.ArgumentParser()
    add_run_args(parser)
    text = " ".join(parser.format_help().split())
    for name in ("warehouse_large", "bookstore", "depot"):
        assert name in text


def test_the_oracle_takes_the_planners_place_in_the_open_profile_only(tmp_path) -> None:
    compose = build_compose(_args(["--world", "bookstore", "--planner", "oracle", "--cache", str(tmp_path)]),
                            tmp_path / "out", name="t")
    planner = compose.services["planner"]
    assert compose.module_of("planner") == "evaluation.oracle" and planner.params["world"] == "bookstore"
    assert compose.services["simulator"].params["ceiling_cache_dir"] == str((tmp_path / "ceilings").resolve())
    frontier = build_compose(_args(["--planner", "frontier"]), tmp_path / "out", name="t")
    assert frontier.module_of("planner") == "services.planner"
    assert frontier.services["planner"].params["strategy"] == "frontier"
    with pytest.raises(ConfigError, match="open profile|--compose sim"):
        build_compose(_args(["--planner", "oracle", "--compose", "secure"]), tmp_path / "out", name="t")


def test_coverage_thresholds_are_fractions_of_the_ceiling() -> None:
    from evaluation.report import TruthSample, coverage_metrics

    def sample(d: float, cov: float, ceiling: float | None) -> TruthSample:
        return TruthSample(0, 0.0, 0.0, 0.0, 0.0, d, cov, 0.0, ceiling)

    truth = [sample(0.0, 0.5, None), sample(10.0, 0.85, 0.9), sample(20.0, 0.87, 0.9), sample(30.0, 0.891, 0.9)]
    m = coverage_metrics(truth)
    assert m["coverage_ceiling"] == 0.9 and m["coverage_of_ceiling"] == pytest.approx(0.99)
    assert m["distance_to_90_m"] == 10.0  # 0.85 >= 0.9 * 0.9
    assert m["distance_to_95_m"] == 20.0  # 0.87 >= 0.855
    assert m["distance_to_99_m"] == 30.0  # 0.891 >= 0.891
    no_ceiling = coverage_metrics([sample(0.0, 0.5, None), sample(5.0, 0.96, None)])
    assert no_ceiling["coverage_ceiling"] is None and no_ceiling["distance_to_95_m"] == 5.0
    assert no_ceiling["distance_to_99_m"] is None


def test_listen_and_router_connect_reach_the_runs_router(tmp_path) -> None:
    compose = build_compose(_args(["--compose", "onboard", "--listen", "tcp/10.77.1.1:7447", "--router-connect",
                                   "tcp/10.77.1.2:7447"]), tmp_path / "out", name="t")
    assert compose.router.listen == ["tcp/127.0.0.1:0", "tcp/10.77.1.1:7447"]
    assert compose.router.connect == ["tcp/10.77.1.2:7447"]
    assert not compose.services["planner"].enabled and not compose.services["belief"].enabled
    assert build_compose(_args([]), tmp_path / "out", name="t").router.listen == ["tcp/127.0.0.1:0"]


def test_the_flags_default_to_the_harness_limits() -> None:
    """``cogmap explore`` and ``bench explore`` without limit flags run under ``Limits()`` (issue 13)."""
    from evaluation.explore import run_limits
    from evaluation.harness import Limits

    assert run_limits(_args([])) == Limits()
    assert run_limits(_args(["--max-steps", "7"])) == Limits(max_steps=7)
