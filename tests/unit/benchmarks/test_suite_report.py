"""Medians that count failures, totals and ratios of a suite (``benchmarks/suite_report.py``)."""

from __future__ import annotations

import json
import math

import cv2
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from benchmarks.suite_report import markdown, median_with_failures, ratio, suite_tables, summarise, table, to_json
from evaluation.charts import tables_figure, write_figure


def run(d95: float | None, *, d90: float | None = 1.0, d99: float | None = None, interventions: int = 0,
        ended: bool = True, of_ceiling: float = 0.99) -> dict:
    return {"distance_to_90_m": d90, "distance_to_95_m": d95, "distance_to_99_m": d99, "interventions": interventions,
            "ended_by_itself": ended, "coverage_of_ceiling": of_ceiling, "coverage_ceiling": 1.0, "distance_m": 50.0,
            "wall_s": 10.0}


def test_a_run_that_never_reached_a_threshold_counts_as_infinity_in_the_median() -> None:
    assert median_with_failures([10.0, 20.0, 30.0]) == 20.0
    assert median_with_failures([10.0, None, 30.0]) == 30.0  # not 20: the failure is the slowest run
    assert median_with_failures([10.0, None, None]) == math.inf
    assert median_with_failures([10.0, 20.0, None, None]) == math.inf
    assert median_with_failures([10.0, 20.0, 30.0, None]) == 25.0
    assert math.isnan(median_with_failures([]))


def test_ratios_of_medians_that_may_have_failed() -> None:
    assert ratio(30.0, 40.0) == pytest.approx(0.75)
    assert ratio(math.inf, 40.0) == math.inf
    assert ratio(30.0, math.inf) == 0.0
    assert ratio(math.inf, math.inf) is None
    assert ratio(math.nan, 3.0) is None


def test_summary_totals_interventions_counts_endings_and_takes_ratios_per_world() -> None:
    runs = {
        "a": {"aif": [run(30.0, interventions=2), run(None, interventions=1, ended=False, of_ceiling=0.9),
                      run(40.0)],
              "frontier": [run(50.0), run(60.0), run(70.0)],
              "oracle": [run(20.0), run(20.0), run(25.0)]},
        "b": {"aif": [run(10.0)], "frontier": [run(None)], "oracle": [run(5.0)]},
        "c": {"aif": [run(None)], "frontier": [run(None)], "oracle": [run(8.0)]},
    }
    s = summarise(runs)
    a = s["worlds"]["a"]["planners"]["aif"]
    assert a["interventions_total"] == 3  # the total, not the largest of one run
    assert a["ended_by_itself"] == 2 and a["d95"] == 40.0 and a["d95_failed"] == 1
    assert a["d99"] == math.inf and a["d99_failed"] == 3
    assert a["coverage_of_ceiling_min"] == 0.9
    ratios = s["worlds"]["a"]["ratios"]
    assert ratios["aif/frontier_d95"] == pytest.approx(40.0 / 60.0)
    assert ratios["aif/oracle_d95"] == pytest.approx(2.0)
    assert s["worlds"]["b"]["ratios"]["aif/frontier_d95"] == 0.0
    assert s["worlds"]["c"]["ratios"]["aif/frontier_d95"] is None  # both failed: no ratio
    assert s["worlds"]["c"]["ratios"]["aif/oracle_d95"] == math.inf
    over = s["overall"]["ratios"]["aif/frontier_d95"]
    assert over["worlds"] == 2 and over["median"] == pytest.approx((40.0 / 60.0 + 0.0) / 2)
    assert s["overall"]["ratios"]["aif/oracle_d95"]["worlds_above_1"] == 3
    planners = s["overall"]["planners"]
    assert planners["aif"]["runs"] == 5 and planners["aif"]["interventions_total"] == 3
    assert planners["aif"]["runs_below_97_percent_of_ceiling"] == 1
    assert planners["aif"]["d95_median_over_worlds"] == 40.0  # worlds a (40), b (10), c (failed)
    # JSON has no infinity: failures are null beside their counts
    text = json.dumps(to_json(s))
    assert "Infinity" not in text and "NaN" not in text
    assert to_json(s)["worlds"]["a"]["planners"]["aif"]["d99"] is None


def test_the_table_shows_failures_totals_and_ratios() -> None:
    runs = {"a": {"aif": [run(30.0, interventions=2), run(None, interventions=1)], "frontier": [run(45.0), run(50.0)]}}
    text = table(summarise(runs))
    assert "| a | aif | 2 | 1.0 | ∞ (1/2 failed) | ∞ (2/2 failed) |" in text
    assert "| 3 |" in text  # interventions: the total
    assert "| a | 1.00 / ∞ / - |" in text  # aif/frontier d90, d95, d99
    assert "median over worlds" in text


def test_the_tables_are_a_matplotlib_figure_with_the_same_cells(tmp_path) -> None:
    runs = {"a": {"aif": [run(30.0, interventions=2), run(None)], "frontier": [run(45.0), run(50.0)]},
            "b": {"aif": [run(10.0)], "frontier": [run(None)]}}
    tables = suite_tables(summarise(runs))
    assert markdown(tables) == table(summarise(runs))
    figure = tables_figure([(t.caption, t.header, t.rows) for t in tables], title="bench explore: worlds")
    assert isinstance(figure.canvas, FigureCanvasAgg)
    drawn = [ax.tables[0] for ax in figure.axes]
    assert len(drawn) == len(tables) == 3
    for t, d in zip(tables, drawn, strict=True):
        cells = d.get_celld()
        assert [cells[0, c].get_text().get_text() for c in range(len(t.header))] == list(t.header)
        for r, row in enumerate(t.rows, start=1):
            assert [cells[r, c].get_text().get_text() for c in range(len(row))] == [x.strip("*") for x in row]
    ratios = drawn[1].get_celld()
    last = len(tables[1].rows)
    assert ratios[last, 0].get_text().get_text() == "median over worlds"
    assert ratios[last, 0].get_text().get_fontweight() == "bold" and ratios[1, 0].get_text().get_fontweight() != "bold"
    assert figure.axes[1].get_title(loc="left").startswith("Ratios of medians")
    write_figure(tmp_path / "table.png", figure)
    image = cv2.imread(str(tmp_path / "table.png"))
    assert image is not None and image.shape[1] >= 800
