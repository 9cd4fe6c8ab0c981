"""End to end: explore warehouse_mini briefly, then reach visited places by pose and by view id.

Bounded: 12 exploration steps, at most 60 s of wall time and 30 m per reach; every process is
local (the composition's router listens on 127.0.0.1). The path ratio is measured against the
shortest collision-free path on the true map (``evaluation.shortest_path_m``).
"""

import csv
import json
import math
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(400)]


def _cli(*args, state_dir, timeout=150):
    return subprocess.run([sys.executable, "-m", "cli.main", *args, "--json", "--quiet"], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "COGMAP_STATE_DIR": str(state_dir)})


@pytest.fixture(scope="module")
def explored(tmp_path_factory):
    root = tmp_path_factory.mktemp("reach")
    out = root / "explored"
    proc = _cli("explore", "--world", "warehouse_mini", "--max-steps", "12", "--max-wall-s", "120",
                "--out", str(out), state_dir=root / "s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return root, out


def _check(result):
    assert result["success"], result
    assert result["planner_says_reached"] and result["final_error_m"] <= 0.5
    if result["path_ratio"] is not None:  # None when start and goal are closer than 0.3 m
        assert result["path_ratio"] <= 2.0, result


def test_reach_a_visited_place_by_pose(explored):
    root, out = explored
    with (out / "trajectory.csv").open() as f:
        rows = list(csv.DictReader(f))
    goal = rows[4]  # a place the exploration stood at, some metres from where it ended
    proc = _cli("reach", "--from", str(out), f"--goal-pose={goal['true_x_m']},{goal['true_y_m']}",
                "--max-wall-s", "60", "--max-distance", "30", "--out", str(root / "by_pose"), state_dir=root / "s1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    _check(result)
    assert json.loads((root / "by_pose" / "reach.json").read_text()) == result
    assert not (out / "reach").exists(), "the exploration folder is kept as it was"


def test_reach_a_visited_place_by_view_id(explored):
    root, out = explored
    from evaluation.report import load_record
    start = load_record(out / "state" / "harness.json").start_pose
    # view 0 is the first thing the exploration saw, at its start pose
    proc = _cli("reach", "--from", str(out), "--goal-view", "0", f"--goal-true={start[0]},{start[1]}",
                "--max-wall-s", "60", "--max-distance", "30", "--out", str(root / "by_view"), state_dir=root / "s2")
    assert proc.returncode == 0, proc.stderr[-2000:]
    _check(json.loads(proc.stdout))


@pytest.mark.timeout(900)
def test_a_goal_picture_not_seen_yet_is_found_by_exploring(tmp_path):
    """Two steps of exploration have not seen the far corner of warehouse_mini; its picture is searched by exploring.

    Judged from the truth: the run ends found (within 1 m of where the picture was taken) or honestly
    not found, never a false reach. Measured: the best look's calibrated probability is about 0.54
    (a look ~0.5 m from the picture, at another heading), below the 0.8 acceptance, so today the
    honest "not found" is the usual end (issue 16 note); the planner must still have explored for it.
    """
    explored = tmp_path / "explored"
    proc = _cli("explore", "--world", "warehouse_mini", "--max-steps", "2", "--max-wall-s", "120", "--out",
                str(explored), state_dir=tmp_path / "s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    picture = tmp_path / "goal.png"
    made = subprocess.run([sys.executable, "-m", "cli.main", "sim", "camera", "--world", "warehouse_mini",
                           "--pose=-0.2,7.9,2.08", "--view", "panorama", "--out", str(picture)], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    proc = _cli("reach", "--from", str(explored), "--goal-image", str(picture), "--max-wall-s", "600",
                "--max-distance", "60", "--out", str(tmp_path / "found"), state_dir=tmp_path / "s1", timeout=800)
    result = json.loads(proc.stdout)
    assert result["goal_true"] == [-0.2, 7.9], "the truth came from the picture's metadata"
    assert not result["false_reach"], result
    assert result["outcome"] in ("reached", "not_found"), {k: v for k, v in result.items() if k != "path_true"}
    assert result["success"] or not result["planner_says_reached"], "a claim must be a success"
    assert result["steps"] > 3, "it had to explore first"
    passed = min(math.hypot(x - (-0.2), y - 7.9) for x, y, *_ in result["path_true"])
    assert passed < 1.5, "the search drove past where the picture was taken"
