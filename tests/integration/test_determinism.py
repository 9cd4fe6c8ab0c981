"""Same world, start and seed on a loaded machine: the same run (issue 17, finding 7).

Before: two runs could part within 15 decisions (on warehouse_mini: decision 13 took action 10 in one
run, 9 in the other, because perception took whichever scan had arrived first); on warehouse_large the
issue measured 42.1 m and 104.1 m to 95 %. ``cogmap bench determinism`` compares every decision and the
true pose at every tick.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(600)]


@pytest.mark.parametrize("planner", ["aif", "frontier"])
def test_two_runs_under_a_cpu_burner_are_identical(tmp_path, planner):
    """The frontier baseline's runs parted in 2 of 6 (a scan lost when its odometry came after the next scan:
    ``test_a_scan_whose_odometry_comes_after_the_next_scan_is_not_lost``)."""
    proc = subprocess.run([sys.executable, "-m", "cli.main", "bench", "determinism", "--world", "warehouse_mini",
                           "--planner", planner, "--runs", "2", "--burners", "1", "--max-steps", "30",
                           "--out", str(tmp_path / "det")],
                          cwd=REPO, capture_output=True, text=True, timeout=580,
                          env={**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state")})
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout)
    assert result["identical_runs"] == 2, result["first_difference"]
    assert result["decisions"][0] > 5
