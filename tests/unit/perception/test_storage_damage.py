"""Perception's view memory on a bad disk (issue 17, finding 4).

Before: a damaged ``views.npz`` was logged and perception started with an empty memory (the views
silently lost, and the next save overwrote the evidence); a failed save was logged and the run went
on as if the views were kept. The memory is now kept in segments (``views/NNNNNN.npz``), each with
its previous generation.
"""

from __future__ import annotations

import errno

import numpy as np
import pytest

from runtime.files import previous_path
from schemas.errors import ServiceFailure
from services.perception import adapter as perception_adapter
from services.perception.adapter import PerceptionHandler
from services.perception.config import PerceptionConfig, ViewMemoryConfig
from services.perception.errors import StorageError
from services.perception.storage import (
    SEGMENT_VIEWS,
    Progress,
    load_progress,
    load_views,
    save_progress,
    save_views,
    segment_path,
)
from services.perception.views import ViewMemory
from tests.fakes import FakeBus

H, W = 48, 256


def memory_of(n: int) -> ViewMemory:
    memory = ViewMemory(ViewMemoryConfig(), height_px=H, width_px=W)
    rng = np.random.default_rng(n)
    for _ in range(n):
        memory.add(rng.integers(0, 255, (H, W), dtype=np.uint8), np.full(W, 2.0, np.float32))
    return memory


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty"])
def test_a_damaged_view_file_is_set_aside_and_the_previous_generation_used(tmp_path, damage, caplog):
    save_views(memory_of(2), tmp_path)
    save_views(memory_of(3), tmp_path)
    path = segment_path(tmp_path, 0)
    blob = path.read_bytes()
    path.write_bytes({"truncate": blob[: len(blob) // 2], "flip": blob[:-10] + bytes([blob[-10] ^ 1]) + blob[-9:],
                      "empty": b""}[damage])
    with caplog.at_level("WARNING"):
        restored = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert restored is not None and len(restored) == 2  # one generation back
    assert path.with_name(path.name + ".damaged").exists()
    assert "failed its checksum" in caplog.text and "using the previous generation" in caplog.text


def test_no_intact_generation_stops_perception_with_one_line(tmp_path):
    save_views(memory_of(2), tmp_path)
    save_views(memory_of(3), tmp_path)
    for path in (segment_path(tmp_path, 0), previous_path(segment_path(tmp_path, 0))):
        path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(StorageError, match="no intact previous generation"):
        load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    save_views(memory_of(1), tmp_path)
    segment_path(tmp_path, 0).write_bytes(b"PK garbage")
    previous_path(segment_path(tmp_path, 0)).unlink(missing_ok=True)
    with pytest.raises(ServiceFailure, match="move the state folder") as info:
        PerceptionHandler(PerceptionConfig(state_dir=str(tmp_path)), FakeBus())
    assert "\n" not in str(info.value)


def test_a_new_view_rewrites_only_the_last_segment_and_a_restart_has_every_view(tmp_path):
    memory = memory_of(2 * SEGMENT_VIEWS + 5)
    saved = save_views(memory, tmp_path)
    first = segment_path(tmp_path, 0).stat().st_mtime_ns, segment_path(tmp_path, 1).stat().st_mtime_ns
    memory.add(np.zeros((H, W), np.uint8), np.full(W, 1.0, np.float32))
    assert save_views(memory, tmp_path, from_view=saved) == saved + 1
    assert (segment_path(tmp_path, 0).stat().st_mtime_ns, segment_path(tmp_path, 1).stat().st_mtime_ns) == first
    assert not previous_path(segment_path(tmp_path, 0)).exists()  # written once: never replaced
    restored = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert restored is not None and len(restored) == len(memory)
    assert np.array_equal(restored.panoramas(), memory.panoramas())
    assert np.array_equal(restored.profiles(), memory.profiles(), equal_nan=True)


def test_a_damaged_full_segment_ends_the_memory_where_its_previous_generation_does(tmp_path, caplog):
    # Segment 0 was last written at its 64th view; its previous generation holds 63. Loading that
    # one and the segment after it would give every later view the id of the one before it.
    memory = memory_of(SEGMENT_VIEWS + 3)
    saved = 0
    small = ViewMemory(ViewMemoryConfig(), height_px=H, width_px=W)
    for k in range(len(memory)):
        small.add(memory.panorama(k), memory.profiles()[k])
        saved = save_views(small, tmp_path, from_view=saved)
    path = segment_path(tmp_path, 0)
    path.write_bytes(path.read_bytes()[:-5])
    with caplog.at_level("WARNING"):
        restored = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert restored is not None and len(restored) == SEGMENT_VIEWS - 1
    assert np.array_equal(restored.panoramas(), memory.panoramas()[: SEGMENT_VIEWS - 1])
    assert not segment_path(tmp_path, 1).exists() and (tmp_path / "views" / "000001.npz.set_aside").exists()
    assert "set aside" in caplog.text


def test_progress_survives_a_damaged_file(tmp_path):
    save_progress(Progress(step=3, mission_id=1, last_goal_id=2), tmp_path)
    save_progress(Progress(step=4, mission_id=1, last_goal_id=3), tmp_path)
    (tmp_path / "progress.json").write_bytes(b"")
    assert load_progress(tmp_path) == Progress(step=3, mission_id=1, last_goal_id=2)


def test_a_full_disk_stops_perception_instead_of_pretending(tmp_path, monkeypatch):
    handler = PerceptionHandler(PerceptionConfig(state_dir=str(tmp_path)), FakeBus())

    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path))

    monkeypatch.setattr(perception_adapter, "save_progress", full)
    from schemas.mission import Mission, MissionKind
    from schemas.simulator import Odometry
    from tests.unit.perception.conftest import make_scan
    handler.handle(Odometry(tick=0, odom_x_m=0, odom_y_m=0, odom_yaw_rad=0, v_mps=0, w_radps=0))
    handler.handle(make_scan(np.full(360, 3.0), tick=0))
    with pytest.raises(ServiceFailure, match=r"cannot save the progress .*: No space left on device \(ENOSPC\)"):
        handler.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
