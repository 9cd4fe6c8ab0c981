import math

import pytest

from evaluation.reach import image_message, run_reach, world_to_believed
from evaluation.report import believed_to_world
from schemas.errors import ConfigError


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (1.5, -2.0, 2.5), (-3.0, 4.0, -1.2)])
def test_world_and_believed_frames_are_inverse(start):
    for x, y in [(0.0, 0.0), (2.0, 1.0), (-4.0, 3.5)]:
        bx, by = world_to_believed(start, x, y)
        assert believed_to_world(start, bx, by) == pytest.approx((x, y))
    assert world_to_believed(start, start[0], start[1]) == pytest.approx((0.0, 0.0))
    c, s = math.cos(start[2]), math.sin(start[2])
    assert world_to_believed(start, start[0] + c, start[1] + s) == pytest.approx((1.0, 0.0))


def test_reach_refuses_a_folder_that_is_not_an_exploration(tmp_path):
    with pytest.raises(ConfigError, match="not the folder"):
        run_reach(tmp_path, tmp_path / "out", goal_pose=(0.0, 0.0))


def test_goal_image_must_be_an_image(tmp_path):
    bad = tmp_path / "goal.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(ConfigError, match="not a readable image"):
        image_message(bad)
