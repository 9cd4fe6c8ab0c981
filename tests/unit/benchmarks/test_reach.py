import math

import numpy as np

from benchmarks.reach import draw_goal_poses, goal_specs, summary_of
from evaluation.goals import ShortestPaths
from evaluation.pictures import read_truth
from worlds.maps import load_world


def test_goal_poses_are_half_near_a_panorama_place_and_all_reachable():
    world = load_world("warehouse_mini")
    paths = ShortestPaths(world)
    looks = [(0.13, 6.02), (1.53, 4.72), (1.83, 6.32)]
    poses = draw_goal_poses(world, looks, (0.13, 6.02), 10, np.random.default_rng(1), paths)
    assert len(poses) == 10
    near = [p for p in poses if p[3] == "near"]
    assert len(near) == 5
    assert all(min(math.dist(p[:2], q) for q in looks) <= 1.0 for p in near)
    for x, y, _yaw, _band in poses:
        assert world.is_free(x, y) and world.clearance_m(x, y) >= 0.3
        assert math.isfinite(paths.length_m((0.13, 6.02), (x, y)))


def test_each_pose_is_a_front_a_panorama_and_a_pose_goal_kind_after_kind(tmp_path):
    world = load_world("warehouse_mini")
    poses = [(0.2, 6.0, 0.5, "near"), (1.5, 4.8, -2.0, "anywhere")]
    specs = goal_specs("warehouse_mini", world, poses, tmp_path, kinds=["front", "panorama", "pose"], max_steps=10,
                       max_wall_s=10.0)
    assert [s.kind for s in specs] == ["front", "front", "panorama", "panorama", "pose", "pose"]
    assert specs[0].image is not None and specs[2].image.width_px >= 3 * specs[2].image.height_px
    truth = read_truth(tmp_path / "goal01_panorama.png")
    assert truth is not None and truth.xy == (1.5, 4.8) and truth.camera == "panorama"
    assert specs[5].pose_xy == (1.5, 4.8) and specs[5].tolerance == 0.5 and specs[1].tolerance == 1.0
    summary = summary_of([{"kind": "pose", "label": "near", "success": True, "false_reach": False,
                           "path_ratio": 1.1, "final_error_m": 0.2}])
    assert summary["pose"]["all"]["success_rate"] == 1.0 and summary["pose"]["near"]["path_ratio_median"] == 1.1
