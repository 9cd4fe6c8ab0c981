import subprocess
import sys

import cv2
import numpy as np
import pytest

from evaluation.pictures import PictureTruth, chunks, encode_picture, read_truth, texts, truth_of, with_text
from tests.conftest import REPO


def test_truth_round_trips_through_the_png_and_opencv_still_reads_the_pixels(tmp_path):
    image = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    truth = PictureTruth("warehouse_large", 4.0, -2.0, 0.7, "front")
    png = encode_picture(image, truth)
    assert truth_of(png) == truth
    assert [kind for kind, _ in chunks(png)][:2] == [b"IHDR", b"tEXt"]
    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(decoded, image)


def test_a_png_without_truth_or_not_a_png_has_none(tmp_path):
    plain = encode_picture(np.zeros((4, 4), np.uint8), None)
    assert truth_of(plain) is None
    assert truth_of(b"not a png") is None
    assert truth_of(with_text(plain, "cogmap:truth", "{not json")) is None
    assert texts(with_text(plain, "Comment", "hello")) == {"Comment": "hello"}


def test_a_corrupted_chunk_is_refused():
    png = bytearray(encode_picture(np.zeros((4, 4), np.uint8), PictureTruth("w", 0.0, 0.0, 0.0)))
    png[40] ^= 0xFF  # inside the tEXt chunk: its CRC no longer matches
    with pytest.raises(ValueError, match="CRC"):
        chunks(bytes(png))
    assert truth_of(bytes(png)) is None


@pytest.mark.timeout(60)
@pytest.mark.parametrize("view", ["front", "panorama"])
def test_sim_camera_writes_the_pose_it_rendered_from(tmp_path, view):
    out = tmp_path / f"{view}.png"
    proc = subprocess.run([sys.executable, "-m", "cli.main", "sim", "camera", "--world", "warehouse_mini",
                           "--pose=0.13,6.02,0.5", "--view", view, "--out", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=50)
    assert proc.returncode == 0, proc.stderr
    truth = read_truth(out)
    assert truth == PictureTruth("warehouse_mini", 0.13, 6.02, 0.5, view)
    image = cv2.imread(str(out))
    assert image is not None and (image.shape[1] >= 3 * image.shape[0]) == (view == "panorama")
