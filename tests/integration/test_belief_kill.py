"""SIGKILL a real belief process at random moments: every restart resumes exactly where it was.

A subprocess (``belief_feeder``) runs the service's ``BeliefHandler`` with a checkpoint folder on
recorded observations (real lidar sweeps) and is killed with SIGKILL after a random delay, so some
kills land in the middle of a journal write or a snapshot. After each kill the folder is restored
in this process and compared, bit for bit, with the belief of an uncheckpointed handler after the
same step; then the process is started again and goes on from there, until it has handled all.
"""

from __future__ import annotations

import os
import random
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from schemas.codec import encode
from services.belief.adapter import BeliefHandler
from services.belief.config import BeliefServiceConfig
from tests.conftest import REPO
from tests.integration.belief_feeder import read_observations
from tests.unit.belief.recorded import recorded, same_belief

COMPACT_EVERY = 4


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_sigkill_at_random_moments_loses_no_acknowledged_step(tmp_path: Path) -> None:
    obs_file = tmp_path / "observations.bin"
    with open(obs_file, "wb") as f:
        for obs in recorded(24, "warehouse_small"):
            body, _ = encode(obs)
            f.write(struct.pack("<I", len(body)) + body)
    observations = read_observations(obs_file)
    reference = BeliefHandler(BeliefServiceConfig())
    after: dict[int, object] = {}
    for obs in observations:
        reference.handle(obs)
        after[obs.step] = reference.belief
    folder = tmp_path / "belief"
    rng = random.Random(14)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    kills, last = 0, -1
    for _attempt in range(40):
        proc = subprocess.Popen([sys.executable, "-m", "tests.integration.belief_feeder", str(obs_file), str(folder),
                                 str(COMPACT_EVERY)], stdout=subprocess.PIPE, text=True, env=env, cwd=REPO)
        assert proc.stdout is not None
        restored_line = proc.stdout.readline()  # imports done, checkpoint restored
        assert restored_line.startswith("restored"), restored_line
        # kill after a few more acknowledged steps, then a random moment into the next one (so some
        # kills land inside a journal write or a snapshot), however fast the machine is
        early: list[str] = []
        for _ in range(rng.randint(0, 3)):
            line = proc.stdout.readline()
            early.append(line)
            if not line.startswith("step"):
                break
        time.sleep(rng.uniform(0.0, 0.08))
        proc.send_signal(signal.SIGKILL)
        out, _ = proc.communicate(timeout=30)
        out = "".join(early) + out
        acknowledged = [int(line.split()[1]) for line in out.splitlines() if line.startswith("step")]
        if acknowledged:
            last = acknowledged[-1]
        kills += proc.returncode == -signal.SIGKILL
        restored = BeliefHandler(BeliefServiceConfig(checkpoint_dir=str(folder),
                                                     checkpoint_compact_every=COMPACT_EVERY)).belief
        # a step printed was journaled and fsync'd; a step being written when the kill came may or may
        # not have reached the disk whole, and its torn tail is set aside
        assert restored.last_step >= last, (restored.last_step, last)
        if restored.last_step >= 0:
            assert same_belief(restored, after[restored.last_step]) == [], restored.last_step  # type: ignore[arg-type]
        if "done" in out or restored.last_step == observations[-1].step:
            break
    assert kills >= 3
    final = BeliefHandler(BeliefServiceConfig(checkpoint_dir=str(folder), checkpoint_compact_every=COMPACT_EVERY))
    assert same_belief(final.belief, reference.belief) == []
