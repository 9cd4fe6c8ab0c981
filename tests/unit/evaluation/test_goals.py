import numpy as np
import pytest

from evaluation.goals import GoalSpec, ShortestPaths, judge, rates
from evaluation.harness import MissionSpan
from evaluation.report import DecisionSample, RunRecord, TruthSample
from worlds.maps import world_from_grid


def _world():
    solid = np.zeros((40, 80), bool)  # 4 m x 2 m open room at 0.05 m
    solid[0, :] = solid[-1, :] = solid[:, 0] = solid[:, -1] = True
    return world_from_grid(solid, resolution_m=0.05)


def _record(end_xy, stage, finished="complete"):
    truth = [TruthSample(0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0),
             TruthSample(10, 1.0, end_xy[0], end_xy[1], 0.0, abs(end_xy[0] - 0.5) + abs(end_xy[1] - 1.0), 0.0, 0.0)]
    decisions = [DecisionSample(1, 1.0, 1.0, 0.0, "goal", -1, -1, 1.0, "why", stage=stage)]
    record = RunRecord(world="room", truth=truth, decisions=decisions)
    span = MissionSpan(finished=finished, truth_from=0, truth_to=2, decisions_from=0, decisions_to=1, beliefs_from=0,
                       beliefs_to=0, interventions=0, wall_s=1.0)
    return record, span


@pytest.fixture
def paths():
    return ShortestPaths(_world())


def test_a_claim_the_truth_contradicts_is_a_false_reach(paths):
    record, span = _record((1.0, 1.0), "goal_reached")
    result = judge(GoalSpec("front", true_xy=(3.5, 1.0)), span, record, paths)
    assert result["planner_says_reached"] and not result["success"]
    assert result["false_reach"] and result["outcome"] == "false_reach"
    assert result["final_error_m"] == pytest.approx(2.5)


def test_reached_within_the_tolerance_of_the_true_goal(paths):
    record, span = _record((3.2, 1.1), "goal_reached")
    image = judge(GoalSpec("panorama", true_xy=(3.5, 1.7)), span, record, paths)
    assert image["success"] and not image["false_reach"] and image["tolerance_m"] == 1.0
    pose = judge(GoalSpec("pose", true_xy=(3.5, 1.7), pose_xy=(3.5, 1.7)), span, record, paths)
    assert not pose["success"] and not pose["false_reach"], "0.5 m for a pose goal"
    assert pose["near_miss"] and pose["outcome"] == "near_miss", "0.67 m: beyond 0.5 m, within 1 m"


def test_success_is_unknown_without_the_truth_and_not_found_is_honest(paths):
    record, span = _record((1.0, 1.0), "goal_reached")
    result = judge(GoalSpec("front"), span, record, paths)
    assert result["success"] is None and result["false_reach"] is None and result["planner_says_reached"]
    record, span = _record((1.0, 1.0), "explore_complete")
    result = judge(GoalSpec("front", true_xy=(3.5, 1.0)), span, record, paths)
    assert result["not_found"] and not result["false_reach"] and result["outcome"] == "not_found"
    record, span = _record((1.0, 1.0), "known_path", finished="max_steps")
    result = judge(GoalSpec("front", true_xy=(3.5, 1.0)), span, record, paths)
    assert not result["planner_says_reached"] and result["outcome"] == "max_steps"


def test_rates_count_false_reaches_and_path_ratios_of_successes(paths):
    results = [judge(GoalSpec("front", true_xy=xy), *reversed(_record(end, stage)), paths)
               for xy, end, stage in [((3.5, 1.0), (3.4, 1.0), "goal_reached"),
                                      ((3.5, 1.0), (1.0, 1.0), "goal_reached"),
                                      ((3.5, 1.0), (1.0, 1.0), "explore_complete")]]
    summary = rates(results)
    assert summary["judged"] == 3
    assert summary["success_rate"] == pytest.approx(1 / 3, abs=1e-3)
    assert summary["false_reach_rate"] == pytest.approx(1 / 3, abs=1e-3)
    assert summary["not_found_rate"] == pytest.approx(1 / 3, abs=1e-3)
    assert summary["path_ratio_median"] == pytest.approx(2.9 / 3.0, abs=0.05)
