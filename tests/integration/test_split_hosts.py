"""One robot over two hosts, for real: its belief and planner in another network namespace than its simulator.

``cogmap bench split --quick`` builds the hosts (a private network namespace for the robot, a nested
one for the server, a veth pair between them: addresses that exist only there), runs a router in
each, linked router to router (``compose/offboard.toml`` with ``--router-connect``), explores
warehouse_mini, cuts the link for 5 s at decision 4 and brings it back. Judged by identity as
``cogmap bench chaos`` judges a kill, and against the same exploration on one host.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from benchmarks.split import namespaces_refused
from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(300)]


def test_a_robot_split_over_two_hosts_explores_as_on_one_and_a_5_s_link_cut_costs_nothing(tmp_path):
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.fail("unshare and ip (util-linux, iproute2) are needed for this test")
    refused = namespaces_refused()
    if refused is not None:
        pytest.skip(refused)  # e.g. a container that forbids user and network namespaces
    env = {"COGMAP_STATE_DIR": str(tmp_path / "state"), "COGMAP_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-m", "cli.main", "bench", "split", "--quick", "--json",
                           "--out", str(tmp_path / "runs")], cwd=REPO, capture_output=True, text=True,
                          timeout=280, env={**os.environ, **env})
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    cut, run = result["cut"], result["run"]
    assert run["finished"] == "complete" and result["one_host"]["finished"] == "complete", result
    assert result["server_router_connect"] == ["tcp/10.77.1.1:7447"]
    assert cut["made"] and cut["restored"] and cut["cut_s"] == 5.0
    assert cut["decisions_during_cut"] == 0, "the planner's decisions crossed a link that was down"
    assert cut["measured"] and cut["places_before"] > 0 and cut["views_before"] > 0
    assert cut["places_lost"] == cut["places_moved"] == cut["views_lost"] == cut["views_changed"] == 0, cut
    assert cut["places_after"] >= cut["places_before"] and cut["views_after"] >= cut["views_before"]
    assert result["same_coverage"], (result["coverage_one_host"], result["coverage_split"])
    assert run["interventions"] == 0
    assert set(result["server_restarts"]) == {"router", "belief", "planner"}
    assert not any(result["server_restarts"].values()), "a service on the server restarted"
    assert not list((tmp_path / "state").glob("*.json")), "a composition was left running"
