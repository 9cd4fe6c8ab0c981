"""The harness's run record on a bad disk (issue 17, finding 4): verified, one generation back."""

from __future__ import annotations

from evaluation.report import RunRecord, load_record, save_record


def test_a_damaged_record_is_set_aside_and_the_previous_one_used(tmp_path):
    path = tmp_path / "harness.json"
    save_record(path, RunRecord(world="warehouse_mini", steps=3, last_mission_id=2))
    save_record(path, RunRecord(world="warehouse_mini", steps=4, last_mission_id=2))
    path.write_bytes(path.read_bytes()[:-5])  # truncated
    record = load_record(path)
    assert record is not None and record.steps == 3 and record.last_mission_id == 2
    assert (tmp_path / "harness.json.damaged").exists()


def test_no_intact_record_is_no_record(tmp_path):
    path = tmp_path / "harness.json"
    path.write_bytes(b"")
    assert load_record(path) is None
