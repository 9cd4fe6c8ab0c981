"""A 10 s stall of any service (SIGSTOP, then SIGCONT) during a real exploration: the run ends as a clean one.

Before (issue 17, finding 3): after a 10 s stall of the belief, observations stayed two steps behind
their moves ("odometry disagrees"), 1,260 of 1,500 decisions were "not localised", the run ended at
its step limit at 92.8 % instead of finishing at 98.3 %, and every service reported healthy. The
harness's re-sent mission made perception look again while a move was under way, and the planner then
decided twice per observation for the rest of the run. Now a re-sent mission keeps its id, and the
planner decides only on a state that answers its move in flight.
"""

from __future__ import annotations

import argparse
import os
import signal
import time

import pytest

from evaluation.explore import add_run_args, run_exploration

pytestmark = [pytest.mark.integration, pytest.mark.slow]
SERVICES = ("simulator", "perception", "belief", "planner", "motion")
STALL_S = 10.0
AT_STEP = 4


def run_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_run_args(parser)
    return parser.parse_args(["--world", "warehouse_mini", "--max-steps", "60", "--max-wall-s", "300"])


class Stall:
    """SIGSTOP ``victim`` at decision ``AT_STEP`` and SIGCONT it ``STALL_S`` later (a VM pause, a long GC)."""

    def __init__(self, victim: str):
        self.victim = victim
        self.pid: int | None = None
        self.stopped_at = 0.0
        self.resumed = False

    def __call__(self, harness, supervisor) -> None:
        if self.pid is None and harness.record.steps >= AT_STEP:
            self.pid = supervisor.children[self.victim].pid
            os.kill(self.pid, signal.SIGSTOP)
            self.stopped_at = time.monotonic()
        elif self.pid is not None and not self.resumed and time.monotonic() - self.stopped_at >= STALL_S:
            os.kill(self.pid, signal.SIGCONT)
            self.resumed = True


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    os.environ.setdefault("COGMAP_STATE_DIR", str(out / "state"))
    return run_exploration(run_args(), out / "run", show_progress=False)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("victim", SERVICES)
def test_a_ten_second_stall_changes_nothing_that_matters(tmp_path, monkeypatch, clean, victim):
    monkeypatch.setenv("COGMAP_STATE_DIR", str(tmp_path / "state"))
    stall = Stall(victim)
    metrics = run_exploration(run_args(), tmp_path / "run", show_progress=False, during=stall)
    assert stall.resumed, "the run ended before the stall was over"
    assert metrics["finished"] == clean["finished"] == "complete"
    # another way may end the run a little earlier (the stop rule weighs what is left against the way
    # there; measured: a stalled perception's run ended at 97.5 % against the clean 98.5 %), but never
    # below the 97 % of the ceiling every exploration must reach (issue 12); the bug ended at 92.8 %
    assert metrics["coverage_of_ceiling"] >= 0.97, (metrics, clean)
    assert abs(metrics["coverage_fraction"] - clean["coverage_fraction"]) <= 0.02, (metrics, clean)
    # doubled moves (the bug) made hundreds of extra decisions; a stalled perception re-observing its
    # last move after its session dropped may add a few and send the robot another way (measured: 37
    # against 32 on a loaded machine, 29 against 22 in a quiet CI run once the clean run got shorter)
    assert metrics["steps"] <= clean["steps"] + max(10, clean["steps"] // 2), "no doubled moves after the stall"
    belief_log = (tmp_path / "run" / "logs" / "belief.log").read_text()
    assert "odometry disagrees" not in belief_log
