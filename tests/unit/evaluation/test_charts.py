"""Charts are matplotlib figures on an Agg canvas (no pyplot, no display) and write PNG files."""

from __future__ import annotations

import sys

import cv2
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg

from evaluation.charts import Curve, coverage_figure, first_reached, goals_figure, write_figure
from evaluation.drawings import draw_coverage
from evaluation.report import RunRecord, TruthSample
from worlds.maps import world_from_grid

XS = [0.0, 5.0, 10.0, 20.0, 30.0, 40.0]
YS = [0.0, 0.5, 0.8, 0.92, 0.96, 0.995]


def test_coverage_figure_has_labelled_axes_guides_and_a_legend_beside_the_axes(tmp_path):
    curves = [Curve(XS, YS, "aif (2 starts)"), Curve(XS, [y * 0.9 for y in YS], "", "tab:blue"),
              Curve(XS, [y * 0.8 for y in YS], "frontier (1 starts)", "tab:red")]
    figure = coverage_figure(curves, title="w: coverage", x_max=50.0, mark_guides=True)
    assert isinstance(figure.canvas, FigureCanvasAgg)
    ax = figure.axes[0]
    assert ax.get_xlabel() == "distance travelled (m)" and "coverage" in ax.get_ylabel()
    assert ax.get_xlim() == (0.0, 50.0)
    guides = sorted(line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == ":")
    assert guides == [0.90, 0.95, 0.99]
    legend = figure.legends[0]
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels[:2] == ["aif (2 starts)", "frontier (1 starts)"]
    assert "90 % at 20.0 m" in labels and "99 % at 40.0 m" in labels
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
    write_figure(tmp_path / "c.png", figure)
    image = cv2.imread(str(tmp_path / "c.png"))
    assert image is not None and image.shape[0] >= 500 and image.shape[1] >= 800
    assert not list(tmp_path.glob("*.tmp.png"))
    assert "matplotlib.pyplot" not in sys.modules


def test_first_reached():
    curve = Curve(XS, YS)
    assert first_reached(curve, 0.95) == 30.0 and first_reached(curve, 0.999) is None


def test_report_coverage_marks_the_way_home(tmp_path):
    record = RunRecord(world="w", parameters={"planner": "aif"}, return_home=True, home_from_distance_m=20.0)
    record.truth = [TruthSample(i, i * 0.1, 0.0, 0.0, 0.0, x, y, 0.0)
                    for i, (x, y) in enumerate(zip(XS, YS, strict=True))]
    figure = draw_coverage(record)
    ax = figure.axes[0]
    solid = [line for line in ax.get_lines() if line.get_linestyle() == "-"]
    dashed = [line for line in ax.get_lines() if line.get_linestyle() == "--" and len(line.get_xdata()) > 2]
    assert list(solid[0].get_xdata()) == XS[:3] and list(dashed[0].get_xdata()) == XS[2:]
    labels = [t.get_text() for t in figure.legends[0].get_texts()]
    assert "way home begins" in labels and "aif exploration" in labels and "way home" in labels


def test_goals_figure_shows_goals_ends_and_path_lengths(tmp_path):
    world = world_from_grid(np.zeros((40, 60), bool), resolution_m=0.1, origin=(-1.0, -2.0))
    goals = [
        {"goal": {"pose": [1.0, 0.5]}, "start_true": [0.0, 0.0], "final_true": [1.1, 0.4], "success": True,
         "path_m": 3.0, "shortest_m": 2.5, "path_true": [[0.0, 0.0], [0.6, 0.1], [1.1, 0.4]]},
        {"goal": {"pose": [4.0, 1.5]}, "start_true": [0.0, 0.0], "final_true": [2.0, 1.0], "success": False,
         "path_m": 9.0, "shortest_m": 5.0},
        {"success": False, "error": "no exploration"},
    ]
    figure = goals_figure(world, goals, title="w: goals")
    ax_map, ax_len = figure.axes
    assert ax_map.get_xlim() == (-1.0, 5.0) and ax_map.get_ylim() == (-2.0, 2.0)
    stars = [line for line in ax_map.get_lines() if line.get_marker() == "*"]
    assert sorted(float(s.get_xdata()[0]) for s in stars) == [1.0, 4.0]
    crosses = [line for line in ax_map.get_lines() if line.get_marker() == "x"]
    assert sorted(float(c.get_xdata()[0]) for c in crosses) == [1.1, 2.0]
    points = {(float(line.get_xdata()[0]), float(line.get_ydata()[0])) for line in ax_len.get_lines()
              if line.get_marker() in ("o", "x")}
    assert points == {(2.5, 3.0), (5.0, 9.0)}
    assert ax_len.get_xlabel().startswith("shortest") and ax_len.get_ylabel() == "path driven (m)"
    paths = [line for line in ax_map.get_lines() if len(line.get_xdata()) == 3]
    assert len(paths) == 1 and list(paths[0].get_xdata()) == [0.0, 0.6, 1.1], "the path driven is drawn"
    write_figure(tmp_path / "g.png", figure)
    assert cv2.imread(str(tmp_path / "g.png")) is not None


def test_a_figure_is_written_durably_and_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    """``write_figure`` goes through ``runtime.files.write_atomic``: fsync'd, and nothing half-written left."""
    import os

    import pytest

    from evaluation.charts import new_figure

    synced: list[int] = []
    fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), fsync(fd))[1])
    path = tmp_path / "coverage.png"
    write_figure(path, new_figure())
    assert len(synced) >= 2  # the file, then its folder
    old = path.read_bytes()

    broken = new_figure()

    def fail(*_args, **_kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(broken, "savefig", fail)
    with pytest.raises(OSError):
        write_figure(path, broken)
    assert path.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == ["coverage.png"]
