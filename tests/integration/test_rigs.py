"""End to end: a lidar-only robot explores warehouse_mini (no camera: views from the lidar's range profile)."""

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(180)]


def test_a_lidar_only_robot_explores_end_to_end(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "explore", "--world", "warehouse_mini", "--rig",
                           "lidar_only", "--max-steps", "12", "--out", str(out), "--json", "--quiet",
                           "--max-wall-s", "120"], cwd=REPO, capture_output=True, text=True, timeout=170,
                          env={**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state"),
                               "COGMAP_CACHE_DIR": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert metrics["rig"] == "lidar_only"
    assert metrics["finished"] in ("max_steps", "complete")
    assert metrics["distance_m"] > 1.0 and metrics["coverage_fraction"] > 0.3
    assert metrics["places"] > 5 and metrics["views"] >= 2, "views come from the range profiles"
    assert metrics["interventions"] == 0 and metrics["rejected_messages"] == 0
    assert (out / "state" / "perception" / "views" / "000000.npz").is_file()
    assert not (out / "state" / "perception" / "looks").exists(), "no camera, no looks"


def test_a_bad_rig_is_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "cli.main", "explore", "--rig", "hexapod", "--out",
                           str(tmp_path / "run")], cwd=REPO, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state")})
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "cogmap explore: error: --rig: no rig 'hexapod' (one of: forward, lidar_only, tb3)"]
