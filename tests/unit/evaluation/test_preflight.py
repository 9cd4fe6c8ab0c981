"""Every mistake on ``cogmap explore``'s command line is one line, exit 2, before any process starts.

Before (issue 17, finding 5): a missing world file, a malformed map yaml, ``resolution: abc`` or 0, a
non-image map and ``--start 1e9,0,0`` gave tracebacks; a map with no free cell, ``--seed -1``,
``--start nan,0,0``, ``--set planner.nonexistent=3`` and ``--set planner.mcts.num_simulations=-1``
gave 31 s of crash-looping children with the reason in a service log; ``--max-distance -5``,
``--max-steps -1``, ``--max-wall-s -3``, ``--set nosuch.x=1`` and ``--start-index 99`` were silently
accepted; a 20,000 x 20,000 px map took about 13 GB of memory and then failed.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from evaluation import explore


@pytest.fixture
def no_process(monkeypatch):
    """Fail the test if a run gets as far as starting the supervisor."""
    class Refused:
        def __init__(self, *_a, **_k):
            raise AssertionError("a process was about to start")

    monkeypatch.setattr(explore, "Supervisor", Refused)


def run(capsys, *argv: str) -> str:
    code = explore.main(["--quiet", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cogmap explore: error: "), err
    assert "Traceback" not in err
    return lines[0]


def write_map(folder: Path, *, yaml: str | None = None, image: np.ndarray | bytes | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    if isinstance(image, bytes):
        (folder / "room.pgm").write_bytes(image)
    else:
        cv2.imwrite(str(folder / "room.pgm"), np.full((40, 40), 254, np.uint8) if image is None else image)
    (folder / "room.yaml").write_text(yaml or "image: room.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    return folder / "room.yaml"


CASES = [
    (["--max-distance", "-5"], "--max-distance must be a positive number"),
    (["--max-steps", "-1"], "--max-steps must be a positive number"),
    (["--max-wall-s", "-3"], "--max-wall-s must be a positive number"),
    (["--seed", "-1"], "--seed must be between 0"),
    (["--start", "nan,0,0"], "not a finite pose"),
    (["--start", "1e9,0,0"], "is outside the map"),
    (["--start=-3.375,7.225,0"], "in or against a wall"),
    (["--start-index", "99"], "has 5 start poses (0 to 4)"),
    (["--set", "nosuch.x=1"], "no service 'nosuch'"),
    (["--set", "planner.nonexistent=3"], "nonexistent: Extra inputs are not permitted"),
    (["--set", "planner.mcts.num_simulations=-1"], "mcts.num_simulations"),
    (["--set", "belief.max_search_radius_m=0"], "max_search_radius_m"),
    (["--world", "no_such_world"], "unknown world 'no_such_world'"),
]


@pytest.mark.parametrize("argv,message", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_a_bad_flag_is_one_line_before_anything_starts(tmp_path, capsys, no_process, argv, message):
    line = run(capsys, "--world", "warehouse_mini", "--out", str(tmp_path / "out"), *argv)
    assert message in line


MAPS = {
    "missing image": ("image: nothing.pgm\nresolution: 0.05\n", None, "does not exist"),
    "malformed yaml": ("image: room.pgm\nresolution: [0.05\n", None, "not valid yaml"),
    "resolution abc": ("image: room.pgm\nresolution: abc\n", None, "resolution must be a number"),
    "resolution 0": ("image: room.pgm\nresolution: 0\n", None, "resolution must be > 0"),
    "not an image": (None, b"this is not an image", "is not a readable image"),
    "no free cell": (None, np.zeros((40, 40), np.uint8), "has no free cell"),
    "20000 x 20000": (None, b"P5\n20000 20000\n255\n" + bytes(64), "over the limit of 25 M cells"),
}


@pytest.mark.parametrize("case", list(MAPS))
def test_a_bad_map_is_one_line_before_anything_starts(tmp_path, capsys, no_process, case):
    yaml, image, message = MAPS[case]
    path = write_map(tmp_path / "map", yaml=yaml, image=image)
    line = run(capsys, "--map", str(path), "--out", str(tmp_path / "out"))
    assert message in line


def test_a_bad_scenario_is_one_line(tmp_path, capsys, no_process):
    scenario = tmp_path / "bad.toml"
    scenario.write_text("this is = = not toml")
    line = run(capsys, "--world", "warehouse_mini", "--scenario", str(scenario), "--out", str(tmp_path / "out"))
    assert "bad.toml" in line


def test_a_missing_world_file_is_one_line(tmp_path, capsys, no_process):
    line = run(capsys, "--map", str(tmp_path / "nothing.yaml"), "--out", str(tmp_path / "out"))
    assert "no such file" in line


def test_a_good_command_line_gets_past_the_checks(tmp_path, capsys, monkeypatch):
    started = []

    class Started(Exception):
        pass

    def supervisor(*_a, **_k):
        started.append(True)
        raise Started

    monkeypatch.setattr(explore, "Supervisor", supervisor)
    with pytest.raises(Started):
        explore.main(["--quiet", "--world", "warehouse_mini", "--out", str(tmp_path / "out"), "--start-index", "4",
                      "--set", "planner.mcts.num_simulations=60", "--seed", "3"])
    assert started
