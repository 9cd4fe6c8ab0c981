"""The kidnapped robot, judged from the truth: the whole system explores, is carried away mid-run, and must notice,
find itself again and never claim to know where it is while it does not.

Each case runs ``cogmap explore --scenario`` (the shipped kidnapped scenarios) a few tens of steps past the teleport
and reads ``metrics.json``: ``expectations.kidnap`` (detected within 3 observations, re-localised within 0.5 m of the
truth within 10, never localised more than 1 m off) and the believed-pose error after the jump. Every process is
local (the composition's router listens on 127.0.0.1) and stopped by the run.
"""

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(1500)]


def _explore(out, state_dir, *args, timeout=1400):
    proc = subprocess.run([sys.executable, "-m", "cli.main", "explore", *args, "--out", str(out), "--quiet", "--json"],
                          cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "COGMAP_STATE_DIR": str(state_dir)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def _check(metrics):
    kidnap = metrics["kidnap"]
    assert kidnap["teleports"], "the scenario carried the robot away"
    event = kidnap["teleports"][0]
    assert metrics["expectations"]["kidnap"]["met"], (metrics["expectations"], event)
    assert event["detected_after_steps"] <= 3 and event["relocalised_after_steps"] <= 10
    assert kidnap["localised_while_wrong"] == 0
    assert metrics["place_error_m_p90"] is not None and metrics["place_error_m_p90"] < 1.0, "the map stays true"


def test_kidnapped_in_warehouse_large(tmp_path):
    metrics = _explore(tmp_path / "run", tmp_path / "s", "--scenario", str(REPO / "scenarios" / "kidnapped.toml"),
                       "--max-steps", "70", "--max-wall-s", "1200")
    _check(metrics)


def test_kidnapped_in_a_generated_office(tmp_path):
    world = tmp_path / "office"
    gen = subprocess.run([sys.executable, "-m", "cli.main", "world", "generate", "--kind", "office", "--area-m2", "150",
                          "--seed", "5", "--out", str(world)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert gen.returncode == 0, gen.stderr
    metrics = _explore(tmp_path / "run", tmp_path / "s", "--map", str(world), "--scenario",
                       str(REPO / "scenarios" / "kidnapped_office.toml"), "--max-steps", "90", "--max-wall-s", "1200")
    _check(metrics)
