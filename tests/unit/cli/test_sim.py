from __future__ import annotations

import json

import cv2
import pytest

from benchmarks import sim as sim_bench
from cli import sim as snapshot


def test_snapshot_writes_a_png_with_map_and_panorama(tmp_path, capsys) -> None:
    out = tmp_path / "snap.png"
    assert snapshot.main(["snapshot", "--world", "warehouse_mini", "--pose=0.13,6.02,0.5", "--out", str(out)]) == 0
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > image.shape[1] > 500
    # The robot's blue disc is drawn at its pose.
    assert (image[..., 0] > 150).sum() > 100


def test_snapshot_reports_bad_poses(tmp_path, capsys) -> None:
    assert snapshot.main(["snapshot", "--world", "warehouse_mini", "--pose=100,0", "--out",
                          str(tmp_path / "x.png")]) == 2
    assert "not in a free cell" in capsys.readouterr().err


def test_snapshot_help() -> None:
    with pytest.raises(SystemExit) as exc:
        snapshot.main(["snapshot", "--help"])
    assert exc.value.code == 0


def test_benchmark_quick_in_process(capsys) -> None:
    assert sim_bench.main(["--quick", "--no-zenoh", "--world", "warehouse_mini", "--ticks", "5"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert {"scan_ms_p50", "camera_rig_ms_p50", "static_shapes", "world"} <= set(result)
