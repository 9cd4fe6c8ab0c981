"""``cogmap bench picture_search``: a picture of a spot a short exploration has not seen, judged from the truth."""

import json

import pytest

from benchmarks import picture_search


@pytest.mark.timeout(120)
def test_a_picture_search_is_judged_from_the_truth(capsys):
    assert picture_search.main(["--goals", "2", "--kinds", "panorama", "--verbose", "--reach-steps", "40"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["world"] == "warehouse_mini" and out["explore_steps"] == 2
    goals = out["goals"]
    assert len(goals) == 2 and all(g["outcome"] in ("reached", "near_miss", "false_reach", "not_found", "max_steps")
                                  for g in goals)
    for g in goals:
        if g["outcome"] == "reached":
            assert g["final_error_m"] <= picture_search.TOLERANCE_M
    summary = out["summary"]["panorama"]
    assert summary["goals"] == 2 and summary["false_reach_rate"] == 0.0
