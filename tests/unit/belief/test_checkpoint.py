"""The belief's journal and snapshots: exact recovery, damaged tails, damaged snapshots, old files.

Every test feeds the same recorded observations (real lidar sweeps, ``recorded``) to a
``BeliefHandler`` with a checkpoint folder and compares what a new handler restores with the
belief a handler without checkpoints had after the same step: bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from services.belief import checkpoint, storage
from services.belief.adapter import BeliefHandler
from services.belief.config import BeliefServiceConfig
from services.belief.core import Belief
from tests.unit.belief.recorded import recorded, same_belief

STEPS = 24
WORLD = "warehouse_small"


@pytest.fixture(scope="module")
def observations() -> tuple:
    return recorded(STEPS, WORLD)


@pytest.fixture(scope="module")
def reference(observations: tuple) -> list[Belief]:
    """The belief after each observation, without checkpoints."""
    h = BeliefHandler(BeliefServiceConfig())
    out = []
    for obs in observations:
        h.handle(obs)
        out.append(h.belief)
    return out


def feed(directory: Path, observations: tuple, *, upto: int, compact_every: int = 1000) -> BeliefHandler:
    """A handler checkpointing into ``directory`` that handled ``observations[:upto]``."""
    h = BeliefHandler(BeliefServiceConfig(checkpoint_dir=str(directory), checkpoint_compact_every=compact_every))
    for obs in observations[:upto]:
        h.handle(obs)
    return h


def restore(directory: Path, compact_every: int = 1000) -> BeliefHandler:
    return BeliefHandler(BeliefServiceConfig(checkpoint_dir=str(directory), checkpoint_compact_every=compact_every))


@pytest.mark.timeout(600)
@pytest.mark.parametrize("compact_every", [1000, 7])
def test_restore_is_exact_after_every_step(tmp_path: Path, observations: tuple, reference: list[Belief],
                                           compact_every: int) -> None:
    h = BeliefHandler(BeliefServiceConfig(checkpoint_dir=str(tmp_path), checkpoint_compact_every=compact_every))
    for k, obs in enumerate(observations):
        h.handle(obs)
        if k % 6 == 5 or k == len(observations) - 1:
            again = restore(tmp_path, compact_every)
            assert same_belief(again.belief, reference[k]) == [], f"step {k}"
            assert (again.map_seq, again.state_seq) == (h.map_seq, h.state_seq)
    if compact_every == 7:
        # one generation kept back: the newest snapshot and journal, and the ones before
        snapshots = sorted(p.name for p in tmp_path.glob("snapshot-*.npz"))
        journals = sorted(p.name for p in tmp_path.glob("journal-*.log"))
        assert len(snapshots) == 2 and len(journals) == 2, (snapshots, journals)


@pytest.mark.timeout(600)
def test_a_restored_handler_goes_on_as_the_one_that_was_killed(tmp_path: Path, observations: tuple) -> None:
    a = feed(tmp_path, observations, upto=12, compact_every=5)
    b = restore(tmp_path, compact_every=5)
    a.store = None  # a is the killed one: it goes on in memory only, as the reference (never two writers)
    for obs in observations[12:]:
        assert list(a.handle(obs)) == list(b.handle(obs))
    c = restore(tmp_path, compact_every=5)
    assert same_belief(c.belief, a.belief) == []


@pytest.mark.timeout(600)
@pytest.mark.parametrize("cut", [1, 12, 100])
def test_a_torn_last_record_is_set_aside_and_the_step_before_restored(tmp_path: Path, observations: tuple,
                                                                     reference: list[Belief], cut: int) -> None:
    feed(tmp_path, observations, upto=10)
    journal = checkpoint.journal_path(tmp_path, 0)
    size = journal.stat().st_size
    records, _ = storage.read_records(journal)
    last = len(storage.encode_record(records[-1]))
    with open(journal, "r+b") as f:  # a write cut short: only part of the last record reached the disk
        f.truncate(size - min(cut, last - 1))
    again = restore(tmp_path)
    assert same_belief(again.belief, reference[8]) == []
    aside = list(tmp_path.glob("journal-*.log.damaged-*"))
    assert len(aside) == 1 and aside[0].stat().st_size == last - min(cut, last - 1)
    assert journal.stat().st_size == size - last
    # it goes on from there: the lost step arrives again (perception republishes it) and is journaled
    again.handle(observations[9])
    assert same_belief(restore(tmp_path).belief, reference[9]) == []


@pytest.mark.timeout(600)
def test_a_flipped_byte_stops_the_replay_at_the_record_before(tmp_path: Path, observations: tuple,
                                                              reference: list[Belief],
                                                              caplog: pytest.LogCaptureFixture) -> None:
    feed(tmp_path, observations, upto=10)
    journal = checkpoint.journal_path(tmp_path, 0)
    records, _ = storage.read_records(journal)
    sizes = [len(storage.encode_record(r)) for r in records]
    offset = sum(sizes[:6]) + storage.HEADER.size + sizes[6] // 2  # inside record 6's payload
    data = bytearray(journal.read_bytes())
    data[offset] ^= 0x40
    journal.write_bytes(bytes(data))
    with caplog.at_level("ERROR"):
        again = restore(tmp_path)
    assert same_belief(again.belief, reference[5]) == []
    assert any("checksum does not match" in r.getMessage() for r in caplog.records)


@pytest.mark.timeout(600)
def test_garbage_after_the_records_is_set_aside(tmp_path: Path, observations: tuple, reference: list[Belief]) -> None:
    feed(tmp_path, observations, upto=6)
    with open(checkpoint.journal_path(tmp_path, 0), "ab") as f:
        f.write(b"\x00" * 37)
    assert same_belief(restore(tmp_path).belief, reference[5]) == []


@pytest.mark.timeout(600)
def test_a_damaged_snapshot_falls_back_one_generation(tmp_path: Path, observations: tuple,
                                                      reference: list[Belief]) -> None:
    feed(tmp_path, observations, upto=20, compact_every=6)
    newest = max(tmp_path.glob("snapshot-*.npz"))
    data = bytearray(newest.read_bytes())
    data[len(data) // 3] ^= 0xFF
    newest.write_bytes(bytes(data))
    again = restore(tmp_path, compact_every=6)
    assert same_belief(again.belief, reference[19]) == []
    assert newest.with_name(newest.name + ".damaged").exists()


@pytest.mark.timeout(600)
def test_an_old_format_1_checkpoint_still_resumes(tmp_path: Path, observations: tuple,
                                                  reference: list[Belief]) -> None:
    belief = reference[9]
    old = tmp_path / "old.npz"
    checkpoint.save_snapshot(old, belief, map_seq=10, state_seq=10)
    with np.load(old) as data:
        arrays = {k: data[k] for k in data.files if k != "links"}
    meta = json.loads(arrays["meta"].tobytes().decode()) | {"format": 1}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(tmp_path / checkpoint.LEGACY_FILE, **arrays)
    old.unlink()
    h = restore(tmp_path)
    assert h.map_seq == 10 and h.belief.last_step == belief.last_step
    assert same_belief(h.belief, belief) == ["links"]  # format 1 did not keep the chained frontier pairs
    assert checkpoint.snapshot_path(tmp_path, 1).exists()  # the old file became the first snapshot
    h.handle(observations[10])
    assert restore(tmp_path).belief.last_step == observations[10].step


def test_records_round_trip_and_reject_damage(tmp_path: Path) -> None:
    path = tmp_path / "j.log"
    journal = storage.Journal(path)
    payloads = [{"a": 1, "b": b"\x00\x01"}, {"c": [1.5, None]}, {}]
    for p in payloads:
        journal.append(p)
    journal.close()
    assert storage.read_records(path) == (payloads, None)
    data = path.read_bytes()
    path.write_bytes(data[:-1])
    records, damage = storage.read_records(path)
    assert records == payloads[:2] and damage is not None and "cut short" in damage.reason
