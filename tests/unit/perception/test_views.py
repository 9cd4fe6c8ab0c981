import io
import math
import os

import numpy as np
import pytest

from runtime.files import unframe
from services.perception.config import PanoramaConfig, ViewMemoryConfig
from services.perception.errors import ImageShapeError, StorageError
from services.perception.panorama import PinholeCamera, project_rig, project_single_image
from services.perception.storage import (
    Progress,
    load_progress,
    load_views,
    save_progress,
    save_views,
)
from services.perception.views import ViewMemory, shift_to_heading

from .conftest import FX, HEIGHT, WIDTH, textured_scene

H, W = 48, 256


def _memory(**kw) -> ViewMemory:
    return ViewMemory(ViewMemoryConfig(**kw), height_px=H, width_px=W)


def _pano(rig, seed: int, yaw: float = 0.0, odom_error: float = 0.0) -> np.ndarray:
    return project_rig(rig.render(textured_scene(seed), yaw), rig.cameras, config=PanoramaConfig(),
                       yaw_rad=yaw + odom_error)


def test_new_views_get_the_next_id_and_match_again(rig):
    memory = _memory()
    first = memory.observe(_pano(rig, 1))
    assert (first.view_id, first.is_new_view, first.score) == (0, True, 0.0)
    second = memory.observe(_pano(rig, 2))
    assert (second.view_id, second.is_new_view) == (1, True)
    again = memory.observe(_pano(rig, 1, yaw=2.0))
    assert (again.view_id, again.is_new_view) == (0, False)
    assert again.score > 0.95
    assert len(memory) == 2


def test_residual_heading_is_found_and_reported(rig):
    memory = _memory()
    memory.add(_pano(rig, 5))
    result = memory.match(_pano(rig, 5, yaw=1.0, odom_error=0.2))
    assert result.view_id == 0
    assert result.heading_offset_rad == pytest.approx(0.2, abs=2 * math.pi / W)
    outside = memory.match(_pano(rig, 5, yaw=1.0, odom_error=1.0))
    assert outside.score < result.score
    assert memory.match(_pano(rig, 5, odom_error=1.0), full_rotation=True).view_id == 0


def test_threshold_is_configurable(rig):
    pano = _pano(rig, 7)
    noisy = np.clip(pano + np.random.default_rng(0).normal(0, 25, pano.shape), 0, 255).astype(np.uint8)
    score = _memory().match(pano).score
    assert score == 0.0
    lenient, strict = _memory(new_view_threshold=0.2), _memory(new_view_threshold=0.99)
    for m in (lenient, strict):
        m.add(pano)
    assert lenient.match(noisy).view_id == 0
    assert strict.match(noisy).view_id == -1
    assert strict.observe(noisy).is_new_view


def test_prefilter_finds_the_view_among_many(rig):
    memory = _memory(top_k=4)
    rng = np.random.default_rng(1)
    for _ in range(300):
        memory.add(rng.integers(0, 255, (H, W), dtype=np.uint8))
    target = memory.add(_pano(rig, 11))
    for _ in range(100):
        memory.add(rng.integers(0, 255, (H, W), dtype=np.uint8))
    result = memory.match(_pano(rig, 11, yaw=-0.7, odom_error=-0.1))
    assert result.view_id == target
    assert result.heading_offset_rad == pytest.approx(-0.1, abs=2 * math.pi / W)


def test_single_camera_image_matches_its_panorama(rig):
    memory = _memory()
    for seed in (20, 21, 22):
        memory.add(_pano(rig, seed))
    image = rig.render(textured_scene(21), 1.3)[0]
    camera = PinholeCamera(WIDTH, HEIGHT, FX, FX, (WIDTH - 1) / 2, (HEIGHT - 1) / 2)
    strip, columns = project_single_image(image, camera, config=PanoramaConfig())
    assert strip.shape[0] == H and 60 < columns.sum() < 90
    assert memory.match_strip(strip).view_id == 1


def test_shape_errors_and_heading_wrap():
    memory = _memory()
    with pytest.raises(ImageShapeError):
        memory.add(np.zeros((10, 10), np.uint8))
    assert shift_to_heading(W // 2, W) == pytest.approx(math.pi)
    assert shift_to_heading(-3, W) == pytest.approx(-3 * 2 * math.pi / W)


def test_persistence_round_trip(rig, tmp_path):
    memory = _memory()
    for seed in (1, 2, 3):
        memory.add(_pano(rig, seed))
    save_views(memory, tmp_path)
    save_progress(Progress(step=4, mission_id=2), tmp_path)
    assert sorted(os.listdir(tmp_path)) == ["progress.json", "views"]
    assert sorted(os.listdir(tmp_path / "views")) == ["000000.npz"]
    restored = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert restored is not None and len(restored) == 3
    assert np.array_equal(restored.panoramas(), memory.panoramas())
    assert restored.match(_pano(rig, 2, yaw=0.5)).view_id == 1
    assert restored.observe(_pano(rig, 9)).view_id == 3
    assert load_progress(tmp_path) == Progress(step=4, mission_id=2)
    assert load_views(tmp_path / "empty", ViewMemoryConfig(), height_px=H, width_px=W) is None
    assert load_progress(tmp_path / "empty") == Progress()


def test_persistence_keeps_range_profiles(rig, tmp_path):
    memory = _memory()
    profile = np.linspace(0.5, 6.0, W).astype(np.float32)
    profile[:10] = np.nan
    memory.add(_pano(rig, 1), profile)
    memory.add(_pano(rig, 2))
    save_views(memory, tmp_path)
    with np.load(io.BytesIO(unframe((tmp_path / "views" / "000000.npz").read_bytes()))) as data:  # behind its checksum
        assert int(data["format_version"]) == 3 and data["range_profiles"].shape == (2, W)
        assert int(data["first_view_id"]) == 0
    restored = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert restored is not None and restored.has_profile(0) and not restored.has_profile(1)
    assert np.array_equal(restored.profiles(), memory.profiles(), equal_nan=True)


def test_format_1_files_load_without_profiles_and_unknown_versions_are_refused(rig, tmp_path):
    panoramas = np.stack([_pano(rig, 1), _pano(rig, 2)])
    np.savez(tmp_path / "views.npz", panoramas=panoramas, format_version=np.int64(1))
    restored = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert restored is not None and len(restored) == 2
    assert not restored.has_profile(0) and not restored.has_profile(1)
    assert restored.match(_pano(rig, 2, yaw=0.5), profile=np.full(W, 2.0)).view_id == 1
    np.savez(tmp_path / "views.npz", panoramas=panoramas, format_version=np.int64(2))
    with pytest.raises(StorageError, match="range_profiles"):
        load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    np.savez(tmp_path / "views.npz", panoramas=panoramas, range_profiles=np.ones((2, W - 1), np.float32),
             format_version=np.int64(2))
    with pytest.raises(StorageError, match="range_profiles"):
        load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    np.savez(tmp_path / "views.npz", panoramas=panoramas, format_version=np.int64(7))
    with pytest.raises(StorageError, match="format_version 7"):
        load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)


def test_a_views_file_from_before_the_segments_loads_and_is_written_out_as_segments(rig, tmp_path):
    panoramas = np.stack([_pano(rig, 1), _pano(rig, 2)])
    profiles = np.full((2, W), 2.5, np.float32)
    np.savez(tmp_path / "views.npz", panoramas=panoramas, range_profiles=profiles, format_version=np.int64(2))
    memory = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert memory is not None and len(memory) == 2 and memory.has_profile(1)
    memory.add(_pano(rig, 3))
    assert save_views(memory, tmp_path) == 3  # a restarted perception's first save: every segment
    (tmp_path / "views.npz").write_bytes(b"")  # the segments are read first now: the old file is not
    restored = load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    assert restored is not None and len(restored) == 3
    assert np.array_equal(restored.panoramas(), memory.panoramas())
    assert np.array_equal(restored.profiles(), memory.profiles(), equal_nan=True)


def test_storage_rejects_another_canvas_and_corrupt_files(rig, tmp_path):
    memory = _memory()
    memory.add(_pano(rig, 1))
    save_views(memory, tmp_path)
    with pytest.raises(StorageError):
        load_views(tmp_path, ViewMemoryConfig(), height_px=32, width_px=W)
    (tmp_path / "views" / "000000.npz").write_bytes(b"not a zip")
    with pytest.raises(StorageError):
        load_views(tmp_path, ViewMemoryConfig(), height_px=H, width_px=W)
    (tmp_path / "progress.json").write_text("{")
    with pytest.raises(StorageError):
        load_progress(tmp_path)
