"""``cogmap bench reach --quick`` from a clean folder: it explores, runs front, panorama and pose goals, prints JSON."""

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(900)]


def test_bench_reach_quick_prints_its_json(tmp_path):
    out = tmp_path / "bench"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "bench", "reach", "--quick", "--json", "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=880,
                          env={**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "s")})
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    goals = summary["warehouse_mini"]["goals"]
    for kind in ("front", "panorama", "pose"):
        rates = goals[kind]["all"]
        assert rates["goals"] == 2 and rates["judged"] == 2
        assert {"success_rate", "false_reach_rate", "not_found_rate", "path_ratio_median", "path_ratio_p90",
                "final_error_m_median"} <= set(rates)
    results = json.loads((out / "results_warehouse_mini.json").read_text())
    assert len(results) == 6 and all(r["success"] is not None for r in results)
    assert (out / "goals_warehouse_mini_front.png").exists() and (out / "summary.json").exists()
