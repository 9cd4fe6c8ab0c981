"""Charts of runs and benchmarks as matplotlib figures: coverage curves, goal reaching, bench tables.

Figures are built with ``matplotlib.figure.Figure`` on an explicit Agg canvas, never through
``pyplot``: no display is needed, no global figure state is kept, and nothing here depends on the
``MPLBACKEND`` of the caller. The map rasters of a report (places over the world, believed against
true trajectory) stay OpenCV drawings in ``report.py``.

Pure functions of plain data, except ``write_figure``, which writes a PNG.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import PercentFormatter

from runtime.files import write_atomic
from worlds.maps import World

GUIDES = (0.90, 0.95, 0.99)
PLANNER_COLOURS = {"aif": "tab:blue", "frontier": "tab:red", "oracle": "tab:green"}
DPI = 110


@dataclass(frozen=True)
class Curve:
    """One coverage-against-distance curve.

    Attributes:
        distance_m: Distance travelled at each sample, metres, non-decreasing.
        coverage: Covered fraction (of the reachable area, or of its ceiling) at each sample, in [0, 1];
            same length.
        label: Legend entry; empty for a curve that shares the entry of an earlier one (same colour).
        colour: A matplotlib colour.
        style: Line style (``"-"``, ``"--"``, ...).
    """

    distance_m: Sequence[float]
    coverage: Sequence[float]
    label: str = ""
    colour: str = "tab:blue"
    style: str = "-"


def new_figure(width_in: float = 8.0, height_in: float = 5.0) -> Figure:
    """A figure with constrained layout on its own Agg canvas (no pyplot)."""
    figure = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def write_figure(path: Path, figure: Figure) -> None:
    """Write ``figure`` as a PNG, durably and atomically (``runtime.files.write_atomic``)."""
    write_atomic(path, lambda f: figure.savefig(f, format="png", dpi=DPI))


def first_reached(curve: Curve, fraction: float) -> float | None:
    """Distance at which ``curve`` first reaches ``fraction`` of coverage (None if never)."""
    for distance, coverage in zip(curve.distance_m, curve.coverage, strict=True):
        if coverage >= fraction:
            return float(distance)
    return None


def _guides(ax: Axes, guides: Sequence[float]) -> None:
    for level in guides:
        ax.axhline(level, color="0.55", linestyle=":", linewidth=0.9, zorder=1)
        ax.text(0.005, level, f"{level * 100:.0f} %", transform=ax.get_yaxis_transform(), color="0.35",
                fontsize=8, va="bottom", ha="left")


def coverage_figure(curves: Sequence[Curve], *, title: str, x_max: float | None = None,
                    guides: Sequence[float] = GUIDES, mark_guides: bool = False,
                    marks: Sequence[tuple[float, str]] = (), ylabel: str = "lidar coverage of the reachable area",
                    xlabel: str = "distance travelled (m)", unit: str = "m") -> Figure:
    """Coverage against distance travelled (the paper's Fig. 6), one line per curve.

    The legend sits outside the axes, right of them, so it never covers a curve.

    Args:
        curves: The curves; curves with an empty label share the legend entry of an earlier one.
        title: Figure title.
        x_max: Right end of the distance axis, metres (default: the longest curve).
        guides: Coverage levels drawn as dotted horizontal lines (90, 95, 99 %).
        mark_guides: Mark where the first labelled curve first reaches each guide (legend says where).
        marks: Vertical lines ``(distance_m, label)``, e.g. where the way home began.
        ylabel: Label of the coverage axis.
        xlabel: Label of the other axis (a team's coverage is drawn against simulated time).
        unit: Unit of the other axis in the guide marks' legend.
    """
    figure = new_figure()
    ax = figure.add_subplot()
    _guides(ax, guides)
    for curve in curves:
        if len(curve.distance_m) == 0:
            continue
        ax.plot(curve.distance_m, curve.coverage, color=curve.colour, linestyle=curve.style, linewidth=1.6,
                label=curve.label or "_nolegend_", zorder=3)
    labelled = next((c for c in curves if c.label and len(c.distance_m)), None)
    if mark_guides and labelled is not None:
        for level in guides:
            at = first_reached(labelled, level)
            if at is not None:
                ax.plot([at], [level], marker="o", markersize=5, color=labelled.colour, linestyle="none", zorder=4,
                        label=f"{level * 100:.0f} % at {at:.1f} {unit}")
    for distance, label in marks:
        ax.axvline(distance, color="0.3", linestyle="--", linewidth=1.0, label=label, zorder=2)
    longest = max((float(c.distance_m[-1]) for c in curves if len(c.distance_m)), default=1.0)
    ax.set_xlim(0.0, x_max if x_max is not None else max(longest, 1.0))
    ax.set_ylim(0.0, 1.02)
    ax.yaxis.set_major_formatter(PercentFormatter(xmax=1.0))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, color="0.92", zorder=0)
    if ax.get_legend_handles_labels()[0]:
        figure.legend(loc="outside right upper", fontsize=9)
    return figure


def _goal_pose(goal: dict[str, Any]) -> tuple[float, float] | None:
    pose = (goal.get("goal") or {}).get("pose") or goal.get("goal_true")
    return (float(pose[0]), float(pose[1])) if pose else None


def goals_figure(world: World, goals: Sequence[dict[str, Any]], *, title: str) -> Figure:
    """Goal reaching (the paper's Fig. 7): where each goal was and where each run ended, and path lengths.

    Left: the world's free space with, per goal, where the run started (the end of the exploration,
    or of the goal before: small circle), the goal pose (star), the path driven (thin line, when the
    result has ``path_true``) and where the robot ended (cross), joined to the goal by a dashed
    line; green reached, red not (a false reach: the planner claimed it). Right: path driven
    against the shortest collision-free path, with the ratio-1 line.

    Args:
        world: The true map (world frame).
        goals: ``reach.json`` results of ``cogmap reach`` (``goal.pose``, ``start_true``,
            ``final_true``, ``success``, ``path_m``, ``shortest_m``); entries without poses are skipped.
        title: Figure title.
    """
    figure = new_figure(11.0, 6.0)
    ax_map, ax_len = figure.subplots(1, 2, width_ratios=[1.0, 1.1])
    x0, y0, x1, y1 = world.extent
    ax_map.imshow(np.where(world.free, 1.0, 0.35), cmap="gray", vmin=0.0, vmax=1.0, extent=(x0, x1, y0, y1),
                  origin="upper", interpolation="nearest", zorder=0)
    for outcome, colour, text in ((True, "tab:green", "reached"), (False, "tab:red", "not reached")):
        group = [g for g in goals if bool(g.get("success")) == outcome and _goal_pose(g) is not None]
        first = True
        for g in group:
            gx, gy = _goal_pose(g) or (math.nan, math.nan)
            end = g.get("final_true")
            start = g.get("start_true")
            if start:
                ax_map.plot([start[0]], [start[1]], marker="o", markersize=4, color="0.2", linestyle="none",
                            label="start" if first and outcome else "_nolegend_", zorder=3)
            path = g.get("path_true")
            if path and len(path) >= 2:
                xs, ys = zip(*path, strict=True)
                ax_map.plot(xs, ys, color=colour, linewidth=0.7, alpha=0.55, zorder=2,
                            label=f"path, {text}" if first else "_nolegend_")
            ax_map.plot([gx], [gy], marker="*", markersize=12, color=colour, markeredgecolor="black",
                        linestyle="none", label=f"goal, {text}" if first else "_nolegend_", zorder=4)
            if end:
                ax_map.plot([gx, end[0]], [gy, end[1]], color=colour, linewidth=1.0, linestyle="--", zorder=3)
                ax_map.plot([end[0]], [end[1]], marker="x", markersize=8, color=colour, linestyle="none",
                            label=f"where it ended, {text}" if first else "_nolegend_", zorder=5)
            first = False
        lengths = [g for g in goals if bool(g.get("success")) == outcome and g.get("shortest_m") and
                   g.get("path_m") is not None]
        if lengths:
            ax_len.plot([g["shortest_m"] for g in lengths], [g["path_m"] for g in lengths], marker="o" if outcome
                        else "x", linestyle="none", color=colour, label=f"{text} ({len(lengths)})", zorder=3)
    ax_map.set_xlim(x0, x1)
    ax_map.set_ylim(y0, y1)
    ax_map.set_aspect("equal")
    ax_map.set_xlabel("world x (m)")
    ax_map.set_ylabel("world y (m)")
    ax_map.set_title("goals and where each run ended")
    if ax_map.get_legend_handles_labels()[0]:
        ax_map.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), ncols=2, fontsize=8, frameon=False)
    shortest = [float(g["shortest_m"]) for g in goals if g.get("shortest_m")]
    driven = [float(g["path_m"]) for g in goals if g.get("shortest_m") and g.get("path_m") is not None]
    top = max([*shortest, *driven, 1.0]) * 1.08
    ax_len.plot([0.0, top], [0.0, top], color="0.5", linestyle="--", linewidth=1.0, label="optimal (ratio 1)",
                zorder=2)
    ax_len.set_xlim(0.0, top)
    ax_len.set_ylim(0.0, top)
    ax_len.set_aspect("equal")
    ax_len.set_xlabel("shortest collision-free path (m)")
    ax_len.set_ylabel("path driven (m)")
    ax_len.set_title("path driven against the shortest path")
    ax_len.grid(True, color="0.92", zorder=0)
    ax_len.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), fontsize=8, frameon=False)
    figure.suptitle(title)
    return figure


def tables_figure(tables: Sequence[tuple[str, Sequence[str], Sequence[Sequence[str]]]], *, title: str) -> Figure:
    """Tables of text as one figure (a bench's ``table.md`` as a picture), stacked top to bottom.

    Each column is as wide as its longest cell; each line of text gets the same height.

    Args:
        tables: ``(caption, header, rows)`` per table; an empty caption draws none. Markdown bold
            (``**x**``) is drawn as bold text.
        title: Figure title.
    """
    char_in, line_in = 0.075, 0.24  # one character and one row at 8 points
    widths = [[max(len(_plain(c)) for c in column) + 2 for column in zip(header, *rows, strict=True)]
              for _, header, rows in tables]
    width_in = max([8.0, *(sum(w) * char_in + 0.4 for w in widths)])
    heights = [len(rows) + 1 + (1.3 if caption else 0.4) for caption, _, rows in tables]
    figure = new_figure(width_in, 0.6 + line_in * sum(heights))
    axes = list(figure.subplots(len(tables), 1, height_ratios=heights, squeeze=False)[:, 0]) if tables else []
    for ax, (caption, header, rows), cols, lines in zip(axes, tables, widths, heights, strict=True):
        ax.axis("off")
        fill = (len(rows) + 1) / lines  # the top of its axes; the caption is the title above, a gap below
        drawn = ax.table(cellText=[[_plain(c) for c in row] for row in rows] or None, colLabels=list(header),
                         cellLoc="left", colLoc="left", colWidths=[w / sum(cols) for w in cols],
                         bbox=(0.0, 1.0 - fill, min(1.0, sum(cols) * char_in / (width_in - 0.4)), fill))
        drawn.auto_set_font_size(False)
        drawn.set_fontsize(8)
        bold = {0, *(k + 1 for k, cells in enumerate(rows) if any(c.startswith("**") for c in cells))}
        for (line, _), cell in drawn.get_celld().items():
            if line in bold:
                cell.set_text_props(fontweight="bold")
            if line == 0:
                cell.set_facecolor("0.9")
        if caption:
            ax.set_title(caption, fontsize=9, loc="left")
    figure.suptitle(title)
    return figure


def _plain(cell: str) -> str:
    return cell.removeprefix("**").removesuffix("**")
