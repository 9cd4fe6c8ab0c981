"""``cogmap bench explore``: the paper's comparison (Table 2, Fig. 6, Fig. 7) in one harness.

For every world, planner and start it runs a whole ``cogmap explore`` (same robot, sensors, motion
service and simulator for both planners) and writes, under ``--out``:

- ``runs/<world>/<planner>/start<k>/``: each run's report folder;
- ``summary.json``: per world and planner the median, min and max of each metric over the starts;
- ``table.md``: distance to 95 % coverage, coverage reached and interventions, like Table 2;
- ``coverage_<world>.png``: coverage against distance of every run, both planners (Fig. 6);
- ``goals.json`` and ``goals_<world>.png``: after each aif run, ``cogmap reach`` to places the run
  took a panorama at, one nearer and one farther than 14 m along the shortest path from where the
  exploration ended: path driven against the shortest path (Fig. 7).

Targets (issue 7): on warehouse_large, median distance to 95 % <= 50 m and <= 0.8 x frontier's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from evaluation.charts import PLANNER_COLOURS, Curve, coverage_figure, goals_figure, write_figure
from evaluation.explore import add_run_args, run_exploration
from evaluation.paths import grid_distances, inflate
from evaluation.reach import run_reach
from evaluation.report import load_record
from schemas.errors import ConfigError
from schemas.robot import RobotBody
from worlds.maps import load_world

METRICS = ("distance_to_90_m", "distance_to_95_m", "distance_to_99_m", "coverage_fraction", "distance_m",
           "interventions", "wall_s", "decision_ms_p50", "decision_ms_p99", "places", "steps",
           "view_coverage_fraction")
SERVICES = ("belief", "planner", "perception", "simulator", "motion")
SERVICE_METRICS = tuple(f"{svc}_{m}" for svc in SERVICES for m in ("handle_ms_p50", "handle_ms_p99", "rss_peak_mb"))
"""Per service, from its last ``Health`` (``metrics.json``'s ``service_handle_ms``)."""


def service_metrics(metrics: dict[str, Any]) -> dict[str, float | None]:
    """``SERVICE_METRICS`` of one run's metrics (None for a service that sent no ``Health``)."""
    costs = metrics.get("service_handle_ms") or {}
    out: dict[str, float | None] = {}
    for svc in SERVICES:
        c = costs.get(svc) or {}
        out.update({f"{svc}_handle_ms_p50": c.get("p50"), f"{svc}_handle_ms_p99": c.get("p99"),
                    f"{svc}_rss_peak_mb": c.get("rss_peak_mb")})
    return out


def spread(values: list[float | None]) -> dict[str, float | None]:
    """Median, min and max of the values that exist, and how many runs lacked one."""
    have = [v for v in values if v is not None]
    if not have:
        return {"median": None, "min": None, "max": None, "missing": len(values)}
    return {"median": round(statistics.median(have), 3), "min": round(min(have), 3), "max": round(max(have), 3),
            "missing": len(values) - len(have)}


def summarise(results: dict[str, dict[str, list[dict[str, Any]]]]) -> dict[str, Any]:
    """Per world and planner, the spread of every metric."""
    return {world: {planner: {m: spread([r.get(m) for r in runs]) for m in METRICS + SERVICE_METRICS}
                    | {"runs": len(runs)}
                    for planner, runs in by_planner.items()} for world, by_planner in results.items()}


def table(summary: dict[str, Any]) -> str:
    """A Markdown table like the paper's Table 2."""
    lines = ["| world | planner | runs | distance to 95 % (m), median [min-max] | distance to 99 % (m) | "
             "coverage reached | interventions (total) |", "|---|---|---|---|---|---|---|"]

    def fmt(s: dict[str, Any], pct: bool = False) -> str:
        if s["median"] is None:
            return "not reached"
        k = 100 if pct else 1
        text = f"{s['median'] * k:.1f} [{s['min'] * k:.1f}-{s['max'] * k:.1f}]"
        return text + (f" ({s['missing']} not reached)" if s["missing"] else "")

    for world, by_planner in summary.items():
        for planner, s in by_planner.items():
            total = s["interventions"]["median"]
            lines.append(f"| {world} | {planner} | {s['runs']} | {fmt(s['distance_to_95_m'])} | "
                         f"{fmt(s['distance_to_99_m'])} | {fmt(s['coverage_fraction'], pct=True)} % | "
                         f"{s['interventions']['max'] if total is not None else '-'} max |")
    return "\n".join(lines) + "\n"


def service_table(summary: dict[str, Any]) -> str:
    """A Markdown table of what the runs cost: decisions, belief and planner handle times, memory, wall time."""
    lines = ["| world | planner | decision p99 (ms) | belief handle p50 / p99 (ms) | planner handle p99 (ms) | "
             "peak RSS belief / planner / perception (MB) | wall (s) |", "|---|---|---|---|---|---|---|"]

    def med(s: dict[str, Any], key: str) -> str:
        v = s.get(key, {}).get("median")
        return "-" if v is None else f"{v:.1f}"

    for world, by_planner in summary.items():
        for planner, s in by_planner.items():
            lines.append(f"| {world} | {planner} | {med(s, 'decision_ms_p99')} | {med(s, 'belief_handle_ms_p50')} / "
                         f"{med(s, 'belief_handle_ms_p99')} | {med(s, 'planner_handle_ms_p99')} | "
                         f"{med(s, 'belief_rss_peak_mb')} / {med(s, 'planner_rss_peak_mb')} / "
                         f"{med(s, 'perception_rss_peak_mb')} | {med(s, 'wall_s')} |")
    return "\n".join(lines) + "\n"


def coverage_curves(world: str, runs: dict[str, list[Path]], out: Path) -> None:
    """All coverage-against-distance curves of one world (Fig. 6), one colour per planner."""
    import csv

    curves = []
    settled = 0.0  # where the slowest run came within 0.5 % of its final coverage: the chart ends past it
    for planner, dirs in runs.items():
        for k, run_dir in enumerate(dirs):
            path = run_dir / "coverage.csv"
            if not path.exists():
                continue
            with open(path) as f:
                rows = list(csv.DictReader(f))
            xs, ys = [float(r["distance_m"]) for r in rows], [float(r["coverage_fraction"]) for r in rows]
            if xs:
                settled = max(settled, next(x for x, y in zip(xs, ys, strict=True) if y >= ys[-1] - 0.005))
            label = f"{planner} ({len(dirs)} starts)" if k == 0 else ""
            curves.append(Curve(xs, ys, label, colour=PLANNER_COLOURS.get(planner, "tab:green")))
    figure = coverage_figure(curves, title=f"{world}: coverage against distance, every run",
                             x_max=max(1.0, 1.2 * settled))
    write_figure(out / f"coverage_{world}.png", figure)


def pick_goals(run_dir: Path, *, near_m: float = 7.0, far_m: float = 20.0) -> list[tuple[float, float, float]]:
    """Two goals of an explored run: ``(x, y, shortest_m)`` near ``near_m`` and near ``far_m`` (> 14 m)."""
    record = load_record(run_dir / "state" / "harness.json")
    if record is None or not record.truth or not record.observation_points:
        return []
    world = load_world(record.world)
    free = inflate(world.free, radius_cells=RobotBody().radius_m / world.resolution_m)
    last = record.truth[-1]
    dist = grid_distances(free, world.cell_of(last.x_m, last.y_m), resolution_m=world.resolution_m)
    options = []
    for x, y in record.observation_points:
        r, c = world.cell_of(x, y)
        if 0 <= r < dist.shape[0] and 0 <= c < dist.shape[1] and dist[r, c] < float("inf"):
            options.append((x, y, float(dist[r, c])))
    goals = []
    near = [o for o in options if 2.0 <= o[2] < 14.0]
    far = [o for o in options if o[2] >= 14.0]
    if near:
        goals.append(min(near, key=lambda o: abs(o[2] - near_m)))
    if far:
        goals.append(min(far, key=lambda o: abs(o[2] - far_m)))
    return goals


def goal_runs(run_dir: Path, out: Path, *, max_wall_s: float) -> list[dict[str, Any]]:
    """``cogmap reach`` from the end of one exploration to its near and far goals."""
    results = []
    for k, (x, y, shortest) in enumerate(pick_goals(run_dir)):
        try:
            result = run_reach(run_dir, out / f"goal{k}", goal_pose=(x, y), max_wall_s=max_wall_s)
        except ConfigError as exc:
            result = {"success": False, "error": str(exc)}
        results.append({**result, "band": "near" if shortest < 14.0 else "far", "grid_shortest_m": round(shortest, 2)})
    return results


def goal_chart(world: str, goals: list[dict[str, Any]], out: Path) -> None:
    """Goal poses and where each reach run ended over the map, and path driven against shortest (Fig. 7)."""
    from worlds.maps import load_world

    figure = goals_figure(load_world(world), goals, title=f"{world}: goal reaching after exploration "
                          f"({sum(bool(g.get('success')) for g in goals)} of {len(goals)} reached)")
    write_figure(out / f"goals_{world}.png", figure)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison and print the summary JSON."""
    parser = argparse.ArgumentParser(prog="cogmap bench explore", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.add_argument("--worlds", default="warehouse_large", help="comma-separated worlds")
    parser.add_argument("--starts", type=int, default=5, help="how many starts of starts.toml per world (1-5)")
    parser.add_argument("--planners", default="aif,frontier", help="comma-separated planners")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_explore"), help="output folder")
    parser.add_argument("--json", action="store_true", help="print the summary JSON to stdout (default)")
    parser.add_argument("--goals", action="store_true", default=True, help=argparse.SUPPRESS)
    parser.add_argument("--no-goals", dest="goals", action="store_false",
                        help="skip the goal-reaching runs after each aif exploration")
    parser.add_argument("--quick", action="store_true", help="one short run per planner on warehouse_mini (tests)")
    args = parser.parse_args(argv)
    worlds = args.worlds.split(",")
    planners = args.planners.split(",")
    starts = range(args.starts)
    if args.quick:
        worlds, starts, args.max_steps, args.max_wall_s = ["warehouse_mini"], range(1), 15, 120.0
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    goals: dict[str, list[dict[str, Any]]] = {}
    dirs: dict[str, dict[str, list[Path]]] = {}
    for world in worlds:
        for planner in planners:
            for k in starts:
                run_dir = args.out / "runs" / world / planner / f"start{k}"
                run_args = argparse.Namespace(**{**vars(args), "world": world, "map": None, "planner": planner,
                                                 "start_index": k, "start": None})
                sys.stderr.write(f"bench explore: {world} {planner} start {k}\n")
                metrics = run_exploration(run_args, run_dir, show_progress=False)
                metrics = {**metrics, **service_metrics(metrics)}
                results.setdefault(world, {}).setdefault(planner, []).append(metrics)
                dirs.setdefault(world, {}).setdefault(planner, []).append(run_dir)
                if planner == "aif" and args.goals:
                    sys.stderr.write(f"bench explore: {world} goal reaching from start {k}\n")
                    goals.setdefault(world, []).extend(goal_runs(run_dir, args.out / "goals" / world / f"start{k}",
                                                                 max_wall_s=min(args.max_wall_s, 300.0)))
        coverage_curves(world, dirs[world], args.out)
        if goals.get(world):
            goal_chart(world, goals[world], args.out)
    summary = summarise(results)
    for world, items in goals.items():
        summary[world]["goal_reaching"] = {
            band: {"goals": len(g), "success_rate": round(sum(bool(x.get("success")) for x in g) / len(g), 3),
                   "path_ratio": spread([x.get("path_ratio") for x in g if x.get("success")])}
            for band in ("near", "far") if (g := [x for x in items if x["band"] == band])
        }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    runs_only = {w: {p: s for p, s in v.items() if p != "goal_reaching"} for w, v in summary.items()}
    (args.out / "table.md").write_text(table(runs_only) + "\n" + service_table(runs_only))
    (args.out / "goals.json").write_text(json.dumps(goals, indent=1) + "\n")
    sys.stdout.write(json.dumps(summary) + "\n")
    return 0
