"""End to end: cogmap explore runs the five services on a small world and writes its report."""

import json
import subprocess
import sys

import cv2
import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(180)]


def test_explore_a_small_world_and_write_the_report(tmp_path, monkeypatch):
    out = tmp_path / "run"
    env_state = tmp_path / "state"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "explore", "--world", "warehouse_mini",
                           "--max-steps", "12", "--out", str(out), "--json", "--quiet", "--max-wall-s", "120"],
                          cwd=REPO, capture_output=True, text=True, timeout=170,
                          env={**__import__("os").environ, "COGMAP_STATE_DIR": str(env_state),
                               "COGMAP_CACHE_DIR": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert metrics == json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] >= 12 or metrics["finished"] == "complete"
    assert metrics["finished"] in ("max_steps", "complete")
    assert metrics["distance_m"] > 1.0
    assert metrics["coverage_fraction"] > 0.3
    assert metrics["places"] > 5
    assert metrics["interventions"] == 0
    assert metrics["rejected_messages"] == 0
    for name in ("map.png", "coverage.png", "drift.png"):
        image = cv2.imread(str(out / name))
        assert image is not None and image.shape[0] > 200, name
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert rows[0].startswith("step,tick,sim_time_s,true_x_m")
    assert len(rows) > 10
    decisions = (out / "decisions.csv").read_text().splitlines()
    assert decisions[0].startswith("step,sim_time_s,distance_m,coverage_fraction,mode")
    assert len(decisions) == metrics["steps"] + 1
    assert (out / "state" / "belief").is_dir() and any((out / "state" / "belief").iterdir())
    assert not list(env_state.glob("*.json")), "the composition's state file should be gone after the run"
    assert metrics["returned_home"] is None
    _check_exports(out, metrics)


def _check_exports(out, metrics):
    """map.yaml loads as a world on the true map's frame; cogmap.json holds the final map."""
    import numpy as np

    from worlds.maps import load_world

    truth = load_world("warehouse_mini")
    exported = load_world(str(out / "map.yaml"))
    rows, cols = np.nonzero(exported.free)
    assert rows.size > 100
    points = [exported.cell_center(int(r), int(c)) for r, c in zip(rows, cols, strict=True)]
    assert np.mean([truth.is_free(x, y) for x, y in points]) > 0.9, "most seen-free cells must be truly free"
    assert exported.free_area_m2 > 0.3 * truth.free_area_m2
    cogmap = json.loads((out / "cogmap.json").read_text())
    assert len(cogmap["places"]) == metrics["places"] and cogmap["transitions"]
    start = cogmap["start_pose_world"]
    first = cogmap["places"][0]
    assert first["believed"] == {"x_m": 0.0, "y_m": 0.0}
    assert (first["world"]["x_m"], first["world"]["y_m"]) == (round(start["x_m"], 4), round(start["y_m"], 4))
    visited = [p for p in cogmap["places"] if p["visited"]]
    assert visited and np.mean([truth.is_free(p["world"]["x_m"], p["world"]["y_m"]) for p in visited]) > 0.9


def test_return_home_drives_back_to_the_start(tmp_path):
    out = tmp_path / "run"
    proc = _explore("--max-steps", "10", "--return-home", "--out", str(out), state_dir=tmp_path / "s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert metrics["home_finished"] == "complete", metrics
    assert metrics["returned_home"] is True and metrics["home_error_m"] <= 0.5
    assert metrics["exploration_distance_m"] > 1.0 and metrics["home_distance_m"] > 0.3
    assert metrics["exploration_distance_m"] + metrics["home_distance_m"] == pytest.approx(metrics["distance_m"],
                                                                                           abs=0.01)
    assert metrics["interventions"] == 0
    _check_exports(out, metrics)


def _explore(*args, state_dir):
    return subprocess.run([sys.executable, "-m", "cli.main", "explore", "--world", "warehouse_mini",
                           "--json", "--quiet", "--max-wall-s", "120", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=170, env={**__import__("os").environ, "COGMAP_STATE_DIR": str(state_dir)})


def test_resume_goes_on_from_the_checkpoints(tmp_path):
    out = tmp_path / "run"
    first = _explore("--max-steps", "8", "--out", str(out), state_dir=tmp_path / "s")
    assert first.returncode == 0, first.stderr[-2000:]
    before = json.loads(first.stdout)
    second = _explore("--max-steps", "16", "--resume", str(out), state_dir=tmp_path / "s")
    assert second.returncode == 0, second.stderr[-2000:]
    after = json.loads(second.stdout)
    # the restored belief remembers what the lidar saw (grid, novelty): on this 23 m² world it may
    # rightly find the exploration complete before step 16
    assert after["steps"] >= 16 or (after["finished"] == "complete" and after["steps"] > before["steps"])
    assert after["places"] >= before["places"]
    assert after["views"] >= before["views"]
    assert after["distance_m"] > before["distance_m"]
    assert after["sim_time_s"] > before["sim_time_s"]
    assert after["interventions"] == 0


@pytest.mark.parametrize("damage", ["emptied", "cut short in its first record"])
def test_resume_over_a_lost_belief_map_is_one_line(tmp_path, damage):
    """Before (issue 17, finding 4): the belief set the damage aside (or found an empty journal) and began a
    new map from nothing; the resumed run went on over it and said "report written"."""
    out = tmp_path / "run"
    first = _explore("--max-steps", "4", "--out", str(out), state_dir=tmp_path / "s")
    assert first.returncode == 0, first.stderr[-2000:]
    folder = out / "state" / "belief"
    (journal,) = folder.glob("journal-*.log")
    assert not list(folder.glob("snapshot-*")), "generation 0: the journal's first record is the whole first step"
    with open(journal, "r+b") as f:
        f.truncate(0 if damage == "emptied" else 100)
    second = _explore("--max-steps", "8", "--resume", str(out), state_dir=tmp_path / "s")
    assert second.returncode == 2, second.stderr[-2000:]
    assert "Traceback" not in second.stderr
    assert second.stderr.strip().splitlines()[-1].startswith(
        "cogmap explore: error: belief: its map came back with "), second.stderr[-2000:]


def test_resume_without_checkpoints_is_a_clear_error(tmp_path):
    proc = _explore("--resume", str(tmp_path / "nothing"), state_dir=tmp_path / "s")
    assert proc.returncode == 2
    assert "no checkpoints" in proc.stderr


def test_exploration_runs_under_the_secure_profile(tmp_path):
    proc = _explore("--compose", "secure", "--max-steps", "6", "--out", str(tmp_path / "run"),
                    state_dir=tmp_path / "s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert metrics["steps"] >= 6 and metrics["distance_m"] > 0.5
    users = (tmp_path / "run" / "secrets" / "users.txt")
    assert users.exists() and users.stat().st_mode & 0o077 == 0


SCENARIOS = sorted(p.stem for p in (REPO / "scenarios").glob("*.toml"))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_shipped_scenario_runs(tmp_path, scenario):
    proc = _explore("--scenario", str(REPO / "scenarios" / f"{scenario}.toml"), "--max-steps", "8",
                    "--out", str(tmp_path / "run"), state_dir=tmp_path / "s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads(proc.stdout)
    assert metrics["interventions"] == 0
    assert metrics["steps"] >= 1
    assert metrics["scenario"].endswith(f"{scenario}.toml")


def test_bench_explore_quick_writes_the_comparison(tmp_path):
    out = tmp_path / "bench"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "bench", "explore", "--quick", "--out",
                           str(out)], cwd=REPO, capture_output=True, text=True, timeout=170,
                          env={**__import__("os").environ, "COGMAP_STATE_DIR": str(tmp_path / "s")})
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    mini = summary["worlds"]["warehouse_mini"]["planners"]
    assert set(mini) >= {"aif", "frontier"}
    assert mini["aif"]["runs"] == 1 and mini["frontier"]["runs"] == 1
    assert {r["planner"] for r in summary["runs"]} == {"aif", "frontier"}
    for planner in mini.values():  # a run that never got there is counted as failed, never dropped
        for level in ("d90", "d95", "d99"):
            assert (planner[level] is None) == (planner[f"{level}_failed"] * 2 >= planner["runs"])
    assert "| warehouse_mini | aif |" in (out / "table.md").read_text()
    assert (out / "coverage_warehouse_mini.png").exists() and (out / "table.png").exists()
    assert json.loads((out / "goals.json").read_text()).get("warehouse_mini") is not None
