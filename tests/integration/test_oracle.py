"""End to end: ``cogmap explore --planner oracle`` explores warehouse_mini on the true map and ends by itself."""

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(300)]


def test_the_oracle_explores_a_small_world_to_its_ceiling(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state")}
    proc = subprocess.run([sys.executable, "-m", "cli.main", "explore", "--world", "warehouse_mini", "--planner",
                           "oracle", "--out", str(out), "--json", "--quiet", "--max-wall-s", "240",
                           "--cache", str(tmp_path / "cache")],
                          cwd=REPO, capture_output=True, text=True, timeout=290, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert metrics["finished"] == "complete" and metrics["ended_by_itself"]
    assert metrics["coverage_ceiling"] is not None and metrics["coverage_ceiling"] > 0.99
    assert metrics["coverage_of_ceiling"] >= 0.97
    assert metrics["distance_to_95_m"] is not None and metrics["distance_to_95_m"] < 20.0
    assert metrics["interventions"] == 0
    assert (tmp_path / "cache" / "ceilings").is_dir() and any((tmp_path / "cache" / "ceilings").iterdir())
    decisions = (out / "decisions.csv").read_text().splitlines()
    assert "oracle:" in decisions[1] and "exploration complete" in decisions[-1]


def test_the_oracle_is_refused_in_the_secure_profile(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "cli.main", "explore", "--world", "warehouse_mini", "--planner",
                           "oracle", "--compose", "secure", "--out", str(tmp_path / "run"), "--quiet"],
                          cwd=REPO, capture_output=True, text=True, timeout=60,
                          env={**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state")})
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "--compose sim" in lines[0]
