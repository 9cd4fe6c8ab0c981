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
    """Two steps of exploration have not seen the west of warehouse_mini; its picture is found by exploring.

    Judged from the truth (the pose in the picture's metadata): the run ends within 1 m of where
    the picture was taken, after exploring (no look of the two steps is within 2 m of it), and the
    planner says so. In-process the search takes about 10 decisions and ends 0.4 m from the spot
    (issue 16, part 3: every fresh look is verified, a promising one is looked at closer, and the
    mission ends at the local search's best look).
    """
    explored = tmp_path / "explored"
    proc = _cli("explore", "--world", "warehouse_mini", "--max-steps", "2", "--max-wall-s", "120", "--out",
                str(explored), state_dir=tmp_path / "s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    from evaluation.report import load_record
    seen = load_record(explored / "state" / "harness.json").observation_points
    spot = (-1.687, 6.696)  # 3.8 m from the looks of the two steps in-process
    assert min(math.hypot(x - spot[0], y - spot[1]) for x, y in seen) > 2.0, "the picture shows a spot not seen yet"
    picture = tmp_path / "goal.png"
    made = subprocess.run([sys.executable, "-m", "cli.main", "sim", "camera", "--world", "warehouse_mini",
                           f"--pose={spot[0]},{spot[1]},3.021", "--view", "panorama", "--out", str(picture)], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    proc = _cli("reach", "--from", str(explored), "--goal-image", str(picture), "--max-wall-s", "600",
                "--max-distance", "60", "--out", str(tmp_path / "found"), state_dir=tmp_path / "s1", timeout=800)
    result = json.loads(proc.stdout)
    brief = {k: v for k, v in result.items() if k != "path_true"}
    assert result["goal_true"] == list(spot), "the truth came from the picture's metadata"
    assert not result["false_reach"], brief
    assert result["outcome"] == "reached" and result["success"] and result["planner_says_reached"], brief
    assert result["final_error_m"] <= 1.0, brief
    assert result["steps"] > 3, "it had to explore first"
