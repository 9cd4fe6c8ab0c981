"""``cogmap bench inprocess``: the deterministic in-process run reports coverage of the same ceiling as a real run."""

import json
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]


def test_an_inprocess_run_measures_its_coverage_against_the_ceiling_it_computed_first(tmp_path):
    cache = tmp_path / "cache"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "bench", "inprocess", "--world", "warehouse_mini",
                           "--max-steps", "6", "--cache", str(cache), "--json"],
                          cwd=REPO, capture_output=True, text=True, timeout=220)
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert metrics["coverage_ceiling"] is not None and 0.9 < metrics["coverage_ceiling"] <= 1.0
    assert metrics["reachable_area_m2"] > 0.0
    assert metrics["coverage_of_ceiling"] == pytest.approx(
        min(1.0, metrics["coverage_fraction"] / metrics["coverage_ceiling"]), abs=2e-4)
    assert any((cache / "ceilings").iterdir()), "the ceiling computed for the run is kept for the next one"
