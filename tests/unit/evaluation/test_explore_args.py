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
