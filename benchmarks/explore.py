"""``cogmap bench explore``: planners against each other on many worlds, in one harness.

Either a suite (``--suite dev``: ``benchmarks/suites/dev.toml``, see ``benchmarks/suite.py``) or
shipped worlds (``--worlds warehouse_large,bookstore --starts 5``). For every world, start and
planner (``aif``, ``frontier``, ``oracle``) it runs a whole ``cogmap explore`` (same robot, sensors,
motion, simulator) and writes, under ``--out``:

- ``runs/<world>/<planner>/start<k>/``: each run's report folder;
- ``summary.json``: every run's key metrics; per world and planner the distance to 90/95/99 % of
  the coverage ceiling (median, a run that never got there counting as infinity: ``null`` and a
  ``failed`` count), runs that ended by themselves, interventions (total), coverage of the
  ceiling; per world the ratios aif/frontier, aif/oracle, frontier/oracle of those medians, and
  the median of each ratio over the worlds (``benchmarks/suite_report.py``);
- ``table.md``: the same as one Markdown table, the ratios and the overall figures, then what the
  runs cost (median decision time, handle times and peak memory of the services); ``table.png``
  the suite's tables as a figure;
- ``coverage_<world>.png``: coverage of the ceiling against distance, every run, one colour per planner;
- with goals (default for ``--worlds``, ``--goals`` for a suite): after each aif run, ``cogmap reach``
  to a near and a far place of the run (``goals.json``, ``goals_<world>.png``; Fig. 7).

Before the runs, generated worlds are written into the cache folder and the coverage ceiling of
every world and start is computed there once. Runs go one at a time by default (``--jobs``).

Targets (issue 12): median over worlds of aif d95 / frontier d95 <= 0.8 and no world above 1.0;
aif d95 / oracle d95 <= 1.5; every run ends by itself at >= 97 % of its ceiling, 0 interventions;
frontier >= 97 % and the oracle >= 99 % of the ceiling everywhere; a dev suite run in 45 minutes.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import multiprocessing
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from benchmarks.goals import goal_chart, goal_runs
from benchmarks.suite import PLANNERS, RunLimits, WorldRun, adhoc_suite, load_suite, prepare, suite_names
from benchmarks.suite_report import service_table, suite_tables, summarise, table, to_json
from evaluation.charts import PLANNER_COLOURS, Curve, coverage_figure, tables_figure, write_figure
from evaluation.explore import add_run_args, build_compose, cache_dir, run_exploration
from schemas.errors import CogmapError
from services.simulator.checkpoint import ensure_ceiling
from services.simulator.config import SimulatorConfig
from worlds.maps import WORLD_NAMES, Pose, load_world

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


KEPT = ("world", "planner", "start_index", "coverage_fraction", "coverage_ceiling", "coverage_of_ceiling",
        "distance_to_90_m", "distance_to_95_m", "distance_to_99_m", "distance_m", "ended_by_itself", "finished",
        "interventions", "stall_kicks", "wall_s", "steps", "decision_ms_p50", "decision_ms_p99", "error",
        *SERVICE_METRICS)


@dataclass(frozen=True)
class Task:
    """One run of the bench."""

    world: WorldRun
    start_index: int
    pose: Pose
    planner: str

    @property
    def label(self) -> str:
        """``world planner start k``."""
        return f"{self.world.label} {self.planner} start {self.start_index}"


def run_args(base: argparse.Namespace, task: Task) -> argparse.Namespace:
    """The ``cogmap explore`` flags of one task (the bench's own flags with the task's world and start)."""
    limits = task.world.limits.over(RunLimits(max_distance_m=base.max_distance, max_steps=base.max_steps,
                                              max_wall_s=base.max_wall_s))
    world = task.world
    return argparse.Namespace(**{
        **vars(base), "world": None if world.generated else world.world,
        "map": Path(world.world) if world.generated else None, "planner": task.planner, "start_index": 0,
        "start": task.pose, "max_distance": limits.max_distance_m, "max_steps": limits.max_steps,
        "max_wall_s": limits.max_wall_s, "return_home": False, "view_port": None})


def run_task(base: argparse.Namespace, task: Task, run_dir: Path) -> dict[str, Any]:
    """Run one task into ``run_dir``; a run that could not be made is a failed run with its ``error``."""
    t0 = time.monotonic()
    try:
        metrics = run_exploration(run_args(base, task), run_dir, show_progress=False)
    except CogmapError as exc:
        metrics = {"error": str(exc), "coverage_fraction": 0.0, "coverage_of_ceiling": 0.0, "distance_m": 0.0,
                   "distance_to_90_m": None, "distance_to_95_m": None, "distance_to_99_m": None,
                   "ended_by_itself": False, "interventions": 0, "wall_s": time.monotonic() - t0}
    return {**metrics, **service_metrics(metrics), "world": task.world.label, "planner": task.planner,
            "start_index": task.start_index}


def precompute_ceilings(base: argparse.Namespace, tasks: list[Task], cache: Path) -> dict[str, list[float]]:
    """The coverage ceiling of every world and start, computed into ``cache/ceilings`` unless there."""
    ceilings: dict[str, list[float]] = {}
    seen: set[tuple[str, int]] = set()
    for task in tasks:
        if (task.world.label, task.start_index) in seen:
            continue
        seen.add((task.world.label, task.start_index))
        compose = build_compose(run_args(base, task), Path("unused"), name="ceiling")
        config = SimulatorConfig.model_validate(compose.params_of("simulator"))
        t0 = time.monotonic()
        _, value = ensure_ceiling(load_world(task.world.world), task.pose[:2], config, cache / "ceilings")
        ceilings.setdefault(task.world.label, []).append(round(value, 5))
        sys.stderr.write(f"bench explore: ceiling of {task.world.label} from start {task.start_index}: "
                         f"{value * 100:.3f} % ({time.monotonic() - t0:.1f} s)\n")
    return ceilings


def coverage_curves(world: str, runs: list[tuple[str, Path, dict[str, Any]]], out: Path) -> None:
    """Coverage of the ceiling against distance for every run of one world, one colour per planner."""
    curves = []
    settled = 0.0  # where the slowest run came within 0.5 % of its final coverage: the chart ends past it
    counts = {p: sum(q == p for q, _, _ in runs) for p, _, _ in runs}
    labelled: set[str] = set()
    for planner, run_dir, metrics in runs:
        path = run_dir / "coverage.csv"
        if not path.exists():
            continue
        with open(path) as f:
            rows = list(csv.DictReader(f))
        ceiling = float(metrics.get("coverage_ceiling") or 1.0)
        xs = [float(r["distance_m"]) for r in rows]
        ys = [float(r["coverage_fraction"]) / ceiling for r in rows]
        if xs:
            settled = max(settled, next(x for x, y in zip(xs, ys, strict=True) if y >= ys[-1] - 0.005))
        label = "" if planner in labelled else f"{planner} ({counts[planner]} runs)"
        labelled.add(planner)
        curves.append(Curve(xs, ys, label, colour=PLANNER_COLOURS.get(planner, "tab:purple")))
    figure = coverage_figure(curves, title=f"{world}: coverage against distance, every run",
                             x_max=max(1.0, 1.2 * settled), ylabel="coverage of the ceiling")
    write_figure(out / f"coverage_{world}.png", figure)


def _parse_list(text: str, what: str, allowed: Sequence[str], parser: argparse.ArgumentParser) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if not items or bad:
        parser.error(f"--{what}: {', '.join(bad) or 'empty'}: choose from {', '.join(allowed)}")
    return items


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit 2), with no usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def make_parser() -> argparse.ArgumentParser:
    """The flags of ``cogmap bench explore``."""
    parser = _Parser(prog="cogmap bench explore", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.add_argument("--suite", help=f"run a suite: {', '.join(suite_names())}, or a suite TOML file")
    parser.add_argument("--worlds", help="comma-separated shipped worlds instead of a suite (default warehouse_large)")
    parser.add_argument("--starts", type=int, help="starts per world, 1-5 (default: the suite's; 5 with --worlds)")
    parser.add_argument("--planners", help=f"comma-separated, of {', '.join(PLANNERS)} (default: the suite's; "
                        "aif,frontier with --worlds)")
    parser.add_argument("--jobs", type=int, default=1, help="runs at once (default 1; each run is five processes)")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_explore"), help="output folder")
    parser.add_argument("--json", action="store_true", help="print the summary JSON to stdout (default)")
    parser.add_argument("--goals", action="store_true", default=None,
                        help="after each aif run, reach a near and a far goal (default with --worlds)")
    parser.add_argument("--no-goals", dest="goals", action="store_false", help="no goal-reaching runs")
    parser.add_argument("--quick", action="store_true", help="one short run per planner on warehouse_mini (tests)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison, write the reports and print the summary JSON."""
    parser = make_parser()
    args = parser.parse_args(argv)
    if args.suite and args.worlds:
        parser.error("give either --suite or --worlds, not both")
    if args.starts is not None and not 1 <= args.starts <= 5:
        parser.error(f"--starts must be 1 to 5, got {args.starts}")
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    planners = _parse_list(args.planners, "planners", PLANNERS, parser) if args.planners else None
    try:
        if args.suite:
            suite = load_suite(args.suite)
        else:
            worlds = ["warehouse_mini"] if args.quick else _parse_list(args.worlds or "warehouse_large", "worlds",
                                                                       WORLD_NAMES, parser)
            suite = adhoc_suite(worlds, starts=1 if args.quick else args.starts or 5,
                                planners=planners or ["aif", "frontier"])
        if args.quick:
            args.max_steps, args.max_wall_s = 15, 120.0
        cache = cache_dir(args.cache)
        worlds_ready = prepare(suite, cache, starts=1 if args.quick else args.starts)
    except CogmapError as exc:
        parser.error(str(exc))
    planners = planners or list(suite.planners)
    goals_on = args.goals if args.goals is not None else not args.suite
    args.seed = suite.seed if args.suite else args.seed
    tasks = [Task(w, k, pose, p) for w in worlds_ready for k, pose in enumerate(w.poses) for p in planners]
    t_suite = time.monotonic()
    try:
        ceilings = precompute_ceilings(args, tasks, cache)
    except CogmapError as exc:
        parser.error(str(exc))
    results = _run_all(args, tasks)
    by_world: dict[str, dict[str, list[dict[str, Any]]]] = {}
    curves: dict[str, list[tuple[str, Path, dict[str, Any]]]] = {}
    goals: dict[str, list[dict[str, Any]]] = {}
    for task, metrics in zip(tasks, results, strict=True):
        by_world.setdefault(task.world.label, {}).setdefault(task.planner, []).append(metrics)
        run_dir = _run_dir(args.out, task)
        curves.setdefault(task.world.label, []).append((task.planner, run_dir, metrics))
        if goals_on and task.planner == "aif" and "error" not in metrics:
            sys.stderr.write(f"bench explore: {task.world.label} goal reaching from start {task.start_index}\n")
            goals.setdefault(task.world.label, []).extend(goal_runs(
                run_dir, args.out / "goals" / task.world.label / f"start{task.start_index}",
                max_wall_s=min(args.max_wall_s, 300.0), world_path=task.world.world))
    args.out.mkdir(parents=True, exist_ok=True)
    for world, runs in curves.items():
        coverage_curves(world, runs, args.out)
    for w in worlds_ready:
        if goals.get(w.label):
            goal_chart(w.label, goals[w.label], args.out, world_path=w.world)
    summary = summarise(by_world)
    out = {"suite": args.suite or "worlds", "planners": planners,
           "starts": {w.label: len(w.poses) for w in worlds_ready}, "ceilings": ceilings,
           "wall_s": round(time.monotonic() - t_suite, 1),
           "runs": [{k: m.get(k) for k in KEPT if k in m} for m in results], **to_json(summary)}
    if goals:
        out["goal_reaching"] = goals
    (args.out / "summary.json").write_text(json.dumps(out, indent=1) + "\n")
    (args.out / "table.md").write_text(table(summary) + "\n" + service_table(by_world))
    write_figure(args.out / "table.png", tables_figure([(t.caption, t.header, t.rows) for t in suite_tables(summary)],
                                                       title=f"cogmap bench explore: {out['suite']}"))
    if goals:
        (args.out / "goals.json").write_text(json.dumps(goals, indent=1) + "\n")
    sys.stdout.write(json.dumps(out) + "\n")
    return 0


def _run_dir(out: Path, task: Task) -> Path:
    return out / "runs" / task.world.label / task.planner / f"start{task.start_index}"


def _run_all(args: argparse.Namespace, tasks: list[Task]) -> list[dict[str, Any]]:
    """Every task's metrics, in task order, ``args.jobs`` at a time."""
    def report(i: int, task: Task, metrics: dict[str, Any]) -> None:
        d95 = metrics.get("distance_to_95_m")
        sys.stderr.write(f"bench explore: [{i + 1}/{len(tasks)}] {task.label}: "
                         f"{(metrics.get('coverage_of_ceiling') or 0.0) * 100:.1f} % of the ceiling in "
                         f"{metrics.get('distance_m') or 0.0:.1f} m, d95 {'-' if d95 is None else f'{d95:.1f} m'}, "
                         f"{metrics.get('finished') or metrics.get('error')}, {metrics.get('wall_s') or 0.0:.0f} s\n")

    if args.jobs == 1:
        results = []
        for i, task in enumerate(tasks):
            sys.stderr.write(f"bench explore: [{i + 1}/{len(tasks)}] {task.label}\n")
            results.append(run_task(args, task, _run_dir(args.out, task)))
            report(i, task, results[-1])
        return results
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=args.jobs, mp_context=context) as pool:
        futures = [pool.submit(run_task, args, task, _run_dir(args.out, task)) for task in tasks]
        for i, (task, future) in enumerate(zip(tasks, futures, strict=True)):
            report(i, task, future.result())
        return [f.result() for f in futures]
