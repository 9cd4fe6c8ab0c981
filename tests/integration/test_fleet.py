"""End to end: two robots explore warehouse_mini together and the team report says what each did."""

import json
import math
import os
import subprocess
import sys

import cv2
import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(170)]


def explore(tmp_path, out, robots: int, steps: int) -> dict:
    proc = subprocess.run([sys.executable, "-m", "cli.main", "explore", "--world", "warehouse_mini", "--robots",
                           str(robots), "--max-steps", str(steps), "--out", str(out), "--json", "--quiet",
                           "--max-wall-s", "110"],
                          cwd=REPO, capture_output=True, text=True, timeout=160,
                          env={**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state"),
                               "COGMAP_CACHE_DIR": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def test_two_robots_explore_one_world_and_write_the_team_report(tmp_path):
    out = tmp_path / "run"
    env_state = tmp_path / "state"
    metrics = explore(tmp_path, out, 2, 10)
    assert metrics == json.loads((out / "metrics.json").read_text())
    assert set(metrics["robots"]) == {"r0", "r1"} and metrics["robot_count"] == 2
    starts = [metrics["robots"][r]["start"] for r in ("r0", "r1")]
    assert math.dist(starts[0][:2], starts[1][:2]) > 1.0, "distinct starts"
    for rid in ("r0", "r1"):
        robot = metrics["robots"][rid]
        assert robot["distance_m"] > 0.5, f"{rid} did not move"
        assert robot["finished"] in ("max_steps", "complete")
        own = json.loads((out / rid / "metrics.json").read_text())  # each robot's own report, from the truth
        assert own["distance_m"] == robot["distance_m"] and own["steps"] >= 1
        trajectory = (out / rid / "trajectory.csv").read_text().splitlines()
        assert len(trajectory) > 5
    assert metrics["robot_collisions"] == 0
    assert metrics["interventions"] == 0
    covered = [metrics["robots"][r]["coverage_fraction"] for r in ("r0", "r1")]
    assert metrics["team_coverage_fraction"] >= max(covered) - 1e-4  # the union covers each robot's part
    assert 0.0 <= metrics["overlap_fraction"] <= 1.0
    assert metrics["time_to_90_s"] is None or metrics["time_to_90_s"] <= metrics["sim_time_s"]
    rows = (out / "team_coverage.csv").read_text().splitlines()
    assert rows[0].startswith("tick,sim_time_s,coverage_fraction") and len(rows) > 10
    for name in ("map.png", "team_coverage.png"):
        image = cv2.imread(str(out / name))
        assert image is not None and image.shape[0] > 200, name
    assert not list(env_state.glob("*.json")), "the composition's state file should be gone after the run"


@pytest.mark.timeout(170)
def test_same_seed_same_team_run(tmp_path):
    """Three robots on one clock: every robot's decisions and true path are the same in two runs."""
    runs = [tmp_path / "a", tmp_path / "b"]
    for out in runs:
        explore(tmp_path, out, 3, 8)
    for rid in ("r0", "r1", "r2"):
        decisions = [[row.split(",")[:9] for row in (out / rid / "decisions.csv").read_text().splitlines()]
                     for out in runs]
        assert decisions[0] == decisions[1] and len(decisions[0]) > 1, rid
        paths = [(out / rid / "coverage.csv").read_text() for out in runs]
        assert paths[0] == paths[1], rid
