"""What a suite measured: medians that count failures, totals, ratios between planners, one table.

Pure functions of the runs' ``metrics.json`` (``evaluation.report.compute_metrics``):

- A distance to 90/95/99 % of the ceiling is a *failure* when the run never got there: it counts
  as infinity in every median, never as a missing value, so a planner that fails half its runs
  has an infinite median (``median_with_failures``). In JSON an infinite value is ``null`` next to a
  ``failed`` count.
- Interventions are the total over the runs; "ended by itself" counts the runs whose planner said
  exploration was complete (not a limit).
- Per world, the ratio of two planners is the ratio of their medians (infinite when only the
  numerator failed, 0 when only the denominator did, undefined when both did); over worlds, the
  median of the defined per-world ratios.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

THRESHOLDS = (("d90", "distance_to_90_m"), ("d95", "distance_to_95_m"), ("d99", "distance_to_99_m"))
RATIOS = (("aif", "frontier"), ("aif", "oracle"), ("frontier", "oracle"))

Runs = Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]]
"""world -> planner -> the metrics of each run."""


def median_with_failures(values: Sequence[float | None]) -> float:
    """The median of ``values`` with every None (a run that never got there) counted as infinity.

    Returns:
        The median (``inf`` when the middle falls on failures), ``nan`` for no values.
    """
    if not values:
        return math.nan
    return float(statistics.median([math.inf if v is None else float(v) for v in values]))


def ratio(numerator: float, denominator: float) -> float | None:
    """``numerator / denominator`` of two medians that may be infinite (None when both are)."""
    if math.isnan(numerator) or math.isnan(denominator):
        return None
    if math.isinf(numerator) and math.isinf(denominator):
        return None
    if math.isinf(denominator):
        return 0.0
    if math.isinf(numerator):
        return math.inf
    return numerator / denominator if denominator > 0 else None


def finite(value: float | None, digits: int = 3) -> float | None:
    """A number for JSON: rounded, None for infinite or undefined."""
    if value is None or math.isinf(value) or math.isnan(value):
        return None
    return round(value, digits)


def planner_summary(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Medians, failures and totals of one planner's runs on one world."""
    out: dict[str, Any] = {"runs": len(runs)}
    for short, key in THRESHOLDS:
        values = [r.get(key) for r in runs]
        out[short] = median_with_failures(values)
        out[f"{short}_failed"] = sum(v is None for v in values)
    of_ceiling = [float(r.get("coverage_of_ceiling") or 0.0) for r in runs]
    out["coverage_of_ceiling_median"] = statistics.median(of_ceiling) if of_ceiling else math.nan
    out["coverage_of_ceiling_min"] = min(of_ceiling) if of_ceiling else math.nan
    out["ended_by_itself"] = sum(bool(r.get("ended_by_itself")) for r in runs)
    out["interventions_total"] = sum(int(r.get("interventions") or 0) for r in runs)
    out["distance_median_m"] = statistics.median([float(r.get("distance_m") or 0.0) for r in runs]) if runs else 0.0
    out["wall_s_total"] = sum(float(r.get("wall_s") or 0.0) for r in runs)
    ceilings = [float(r["coverage_ceiling"]) for r in runs if r.get("coverage_ceiling") is not None]
    out["coverage_ceiling"] = min(ceilings) if ceilings else None
    return out


def world_ratios(by_planner: Mapping[str, Mapping[str, Any]]) -> dict[str, float | None]:
    """``aif/frontier_d95`` etc. of one world, for the planners it ran."""
    out: dict[str, float | None] = {}
    for a, b in RATIOS:
        if a in by_planner and b in by_planner:
            for short, _ in THRESHOLDS:
                out[f"{a}/{b}_{short}"] = ratio(by_planner[a][short], by_planner[b][short])
    return out


def summarise(runs: Runs) -> dict[str, Any]:
    """The suite's summary: per world and planner, per-world ratios, and the overall figures.

    Returns:
        ``{"worlds": {world: {"planners": {...}, "ratios": {...}}}, "overall": {...}}`` with plain
        floats (``inf`` where a median failed; ``to_json`` makes it JSON).
    """
    worlds: dict[str, Any] = {}
    for world, by_planner in runs.items():
        planners = {p: planner_summary(r) for p, r in by_planner.items()}
        worlds[world] = {"planners": planners, "ratios": world_ratios(planners)}
    overall: dict[str, Any] = {"worlds": len(worlds), "ratios": {}, "planners": {}}
    keys = sorted({k for w in worlds.values() for k in w["ratios"]})
    for key in keys:
        defined = [w["ratios"][key] for w in worlds.values() if w["ratios"].get(key) is not None]
        overall["ratios"][key] = {
            "median": float(statistics.median(defined)) if defined else None,
            "max": max(defined) if defined else None,
            "worlds": len(defined),
            "worlds_above_1": sum(v > 1.0 for v in defined),
        }
    names = sorted({p for w in worlds.values() for p in w["planners"]})
    for planner in names:
        mine = [w["planners"][planner] for w in worlds.values() if planner in w["planners"]]
        overall["planners"][planner] = {
            "runs": sum(m["runs"] for m in mine),
            "ended_by_itself": sum(m["ended_by_itself"] for m in mine),
            "interventions_total": sum(m["interventions_total"] for m in mine),
            "runs_below_97_percent_of_ceiling": sum(
                sum(float(r.get("coverage_of_ceiling") or 0.0) < 0.97 for r in runs[w][planner])
                for w in runs if planner in runs[w]),
            "wall_s_total": round(sum(m["wall_s_total"] for m in mine), 1),
            **{f"{short}_median_over_worlds": median_with_failures([m[short] for m in mine])
               for short, _ in THRESHOLDS},
        }
    return {"worlds": worlds, "overall": overall}


def to_json(value: Any) -> Any:
    """``value`` with every infinite or undefined float replaced by None (failures are counted beside)."""
    if isinstance(value, dict):
        return {k: to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json(v) for v in value]
    if isinstance(value, float):
        return finite(value, 4)
    return value


def _metres(value: float, failed: int, runs: int) -> str:
    text = "∞" if math.isinf(value) else "-" if math.isnan(value) else f"{value:.1f}"
    return text + (f" ({failed}/{runs} failed)" if failed else "")


def _ratio(value: float | None) -> str:
    if value is None:
        return "-"
    return "∞" if math.isinf(value) else f"{value:.2f}"


@dataclass(frozen=True)
class TextTable:
    """One table of text cells with an optional caption: written as Markdown and drawn as a figure."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""


def suite_tables(summary: Mapping[str, Any]) -> list[TextTable]:
    """The suite's tables: one row per world and planner, the ratios (if any), the overall figures."""
    rows = []
    for world, item in summary["worlds"].items():
        for planner, s in item["planners"].items():
            n = s["runs"]
            rows.append((world, planner, str(n), _metres(s["d90"], s["d90_failed"], n),
                         _metres(s["d95"], s["d95_failed"], n), _metres(s["d99"], s["d99_failed"], n),
                         f"{s['coverage_of_ceiling_median'] * 100:.1f} % [{s['coverage_of_ceiling_min'] * 100:.1f} %]",
                         f"{s['ended_by_itself']}/{n}", str(s["interventions_total"])))
    tables = [TextTable(("world", "planner", "runs", "d90 (m)", "d95 (m)", "d99 (m)",
                         "coverage of ceiling, median [min]", "ended by itself", "interventions (total)"),
                        tuple(rows))]
    worlds = summary["worlds"].values()
    ratio_keys = [f"{a}/{b}" for a, b in RATIOS if any(f"{a}/{b}_d95" in w["ratios"] for w in worlds)]
    if ratio_keys:
        rows = [(world, *(" / ".join(_ratio(item["ratios"].get(f"{key}_{short}")) for short, _ in THRESHOLDS)
                          for key in ratio_keys)) for world, item in summary["worlds"].items()]
        overall = summary["overall"]["ratios"]
        rows.append(("**median over worlds**",
                     *(" / ".join(_ratio((overall.get(f"{key}_{short}") or {}).get("median"))
                                  for short, _ in THRESHOLDS) for key in ratio_keys)))
        tables.append(TextTable(("world", *ratio_keys), tuple(rows),
                                caption="Ratios of medians (d90 / d95 / d99; ∞: only the first planner failed, "
                                        "0: only the second, -: both):"))
    rows = []
    for planner, s in summary["overall"]["planners"].items():
        medians = " / ".join(_metres(s[f"{short}_median_over_worlds"], 0, 0) for short, _ in THRESHOLDS)
        rows.append((planner, str(s["runs"]), str(s["ended_by_itself"]), str(s["interventions_total"]),
                     str(s["runs_below_97_percent_of_ceiling"]), medians, f"{s['wall_s_total']:.0f}"))
    tables.append(TextTable(("planner", "runs", "ended by itself", "interventions (total)",
                             "runs below 97 % of the ceiling", "median over worlds d90 / d95 / d99 (m)", "wall (s)"),
                            tuple(rows)))
    return tables


def markdown(tables: Sequence[TextTable]) -> str:
    """``tables`` as Markdown, a blank line between them and around each caption."""
    blocks = []
    for t in tables:
        lines = ([t.caption, ""] if t.caption else []) + ["| " + " | ".join(t.header) + " |",
                                                          "|---|" + "---|" * (len(t.header) - 1)]
        lines += ["| " + " | ".join(row) + " |" for row in t.rows]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def table(summary: Mapping[str, Any]) -> str:
    """The suite as Markdown: one row per world and planner, then the ratios, then the overall figures."""
    return markdown(suite_tables(summary))


def service_table(runs: Runs) -> str:
    """What the runs cost, as Markdown.

    Per world and planner the medians of the decision time, the belief's and planner's handle
    times, peak memory and wall time (from each run's last ``Health``).
    """
    lines = ["| world | planner | decision p99 (ms) | belief handle p50 / p99 (ms) | planner handle p99 (ms) | "
             "peak RSS belief / planner / perception (MB) | wall (s) |", "|---|---|---|---|---|---|---|"]
    for world, by_planner in runs.items():
        for planner, items in by_planner.items():
            def med(key: str, items: Sequence[Mapping[str, Any]] = items) -> str:
                values = [float(r[key]) for r in items if r.get(key) is not None]
                return f"{statistics.median(values):.1f}" if values else "-"

            lines.append(f"| {world} | {planner} | {med('decision_ms_p99')} | {med('belief_handle_ms_p50')} / "
                         f"{med('belief_handle_ms_p99')} | {med('planner_handle_ms_p99')} | "
                         f"{med('belief_rss_peak_mb')} / {med('planner_rss_peak_mb')} / "
                         f"{med('perception_rss_peak_mb')} | {med('wall_s')} |")
    return "\n".join(lines) + "\n"
