"""``cogmap bench picture_search``: goal pictures of spots a short exploration has not seen, in-process.

The whole loop runs in this process (``benchmarks.inprocess``: the services' own handlers,
deterministic). For each goal the world is explored for ``--explore-steps`` decisions from its
start, then a reach mission is given the picture (``services.simulator.pictures``: the front camera
image or the rig's panorama) of a random reachable pose with a random heading (``benchmarks.reach``
draws them: half within 1 m of where the short exploration looked, half anywhere), and run until the
planner ends it or ``--reach-steps`` decisions. Each goal starts from the same short exploration.

Judged from the truth as ``evaluation.goals`` judges a goal: ``reached`` (the planner says reached
and the robot is within 1 m of the picture's pose), ``near_miss`` (it says reached, 1-2 m away),
``false_reach`` (it says reached, farther), ``not_found`` (it ends without a claim), or the limit.
Printed: per kind the rates, median decisions and median final error of the reached goals;
``--verbose`` also every goal (where the robot passed nearest, how many decisions were a picture
goal's look closer, GOAL_PROBE).

Targets (issue 16, part 3): false_reach_rate 0; goals not seen yet found by exploring or reported
not found honestly.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.inprocess import SERVICES, InProcessBus, Recorder, _wire, service_configs
from benchmarks.reach import draw_goal_poses
from evaluation.explore import add_run_args, build_compose
from evaluation.goals import FALSE_REACH_FACTOR, IMAGE_TOLERANCE_M, ShortestPaths, array_image
from evaluation.harness import Limits
from evaluation.preflight import world_of
from evaluation.report import RunRecord
from schemas.base import Message
from schemas.errors import CogmapError
from schemas.mission import Mission, MissionKind
from schemas.planner import Decision, DecisionStage
from services.simulator.core import Simulator
from services.simulator.pictures import goal_picture
from worlds.maps import load_world

TOLERANCE_M = IMAGE_TOLERANCE_M
"""A picture goal is reached within this of where the picture was taken (``evaluation.goals``)."""


class Run:
    """The in-process loop after a short exploration: its bus, recorder and record."""

    def __init__(self, args: argparse.Namespace, explore_steps: int) -> None:
        self.bus = InProcessBus()
        self.record = RunRecord(world="", parameters={})
        self.recorder = Recorder(self.bus, self.record, Limits(max_steps=explore_steps, max_distance_m=1e9,
                                                                max_wall_s=1e9))
        configs = service_configs(args)
        handlers = {}
        for name, (_cls, build) in SERVICES.items():
            spec, handler = build(configs[name], self.bus)
            _wire(self.bus, spec, handler)
            handlers[name] = handler
        for name in SERVICES:
            start = getattr(handlers[name], "on_start", None)
            for out in (start() if start is not None else None) or ():
                self.bus.publish(out)
        while self.recorder.truth is None and self.bus.step():
            pass
        self.bus.publish(Mission(mission_id=1, kind=MissionKind.EXPLORE))
        while not self.recorder.done_reason and self.bus.step():
            pass
        self.looked = list(self.record.observation_points)
        """Where the short exploration looked (true positions)."""

    def reach(self, image: np.ndarray, steps: int) -> list[Decision]:
        """Pursue a picture goal for at most ``steps`` decisions; its decisions."""
        decisions: list[Decision] = []

        def keep(msg: Message) -> None:
            if isinstance(msg, Decision):
                decisions.append(msg)

        self.bus.subscribe(Decision, keep, lambda key, exc: None)
        self.recorder.limits = Limits(max_steps=self.record.steps + steps, max_distance_m=1e9, max_wall_s=1e9)
        self.recorder.done_reason = ""
        self.bus.publish(Mission(mission_id=2, kind=MissionKind.REACH, goal_image=array_image(image),
                                 exploration_weight=0.0))
        while not self.recorder.done_reason and self.bus.step():
            pass
        return decisions


def judge(run: Run, decisions: list[Decision], xy: tuple[float, float]) -> dict[str, Any]:
    """One goal's outcome from the truth."""
    t = run.recorder.truth
    if t is None:
        raise CogmapError("the simulator published no truth")
    error = math.hypot(t.true_x_m - xy[0], t.true_y_m - xy[1])
    last = decisions[-1] if decisions else None
    says = last is not None and last.done and last.diagnostics is not None and \
        last.diagnostics.stage is DecisionStage.GOAL_REACHED
    if says:
        outcome = "reached" if error <= TOLERANCE_M else (
            "false_reach" if error > FALSE_REACH_FACTOR * TOLERANCE_M else "near_miss")
    else:
        outcome = "not_found" if last is not None and last.done else run.recorder.done_reason or "stalled"
    return {"outcome": outcome, "final_error_m": round(error, 3), "steps": len(decisions),
            "passed_m": round(min(math.hypot(s.x_m - xy[0], s.y_m - xy[1]) for s in run.record.truth), 3),
            "probes": sum(1 for d in decisions if d.diagnostics is not None
                          and d.diagnostics.stage is DecisionStage.GOAL_PROBE)}


def summary_of(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates, median decisions and median final error of the reached goals, per kind."""
    out: dict[str, Any] = {}
    for kind in sorted({r["kind"] for r in results}):
        mine = [r for r in results if r["kind"] == kind]
        reached = [r["final_error_m"] for r in mine if r["outcome"] == "reached"]
        out[kind] = {"goals": len(mine),
                     **{f"{o}_rate": round(sum(r["outcome"] == o for r in mine) / len(mine), 3)
                        for o in ("reached", "near_miss", "false_reach", "not_found")},
                     "median_steps": float(np.median([r["steps"] for r in mine])),
                     "final_error_m_median": round(float(np.median(reached)), 3) if reached else None}
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cogmap bench picture_search", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.add_argument("--explore-steps", type=int, default=2, help="decisions of the short exploration")
    parser.add_argument("--goals", type=int, default=8, help="goal poses (each: every kind of --kinds)")
    parser.add_argument("--kinds", default="panorama,front", help="picture kinds: front, panorama")
    parser.add_argument("--reach-steps", type=int, default=100, help="decisions allowed per goal")
    parser.add_argument("--goal-seed", type=int, default=1, help="seed of the goal poses")
    parser.add_argument("--verbose", action="store_true", help="also print every goal")
    parser.add_argument("--json", action="store_true", help="print JSON (the default)")
    parser.set_defaults(world="warehouse_mini")
    args = parser.parse_args(argv)
    try:
        spec = world_of(build_compose(args, Path("/nonexistent-inprocess"), name="inprocess"))
        world = load_world(spec)
        first = Run(args, args.explore_steps)
        end = first.recorder.truth
        if end is None:
            raise CogmapError("the simulator published no truth")
        poses = draw_goal_poses(world, first.looked, (end.true_x_m, end.true_y_m), args.goals,
                                np.random.default_rng(args.goal_seed), ShortestPaths(world))
        sim = Simulator.from_world(spec, seed=0)
        results = []
        for kind in args.kinds.split(","):
            for k, (x, y, yaw, band) in enumerate(poses):
                run = Run(args, args.explore_steps)
                sim.teleport(x, y, yaw)
                decisions = run.reach(goal_picture(sim, view=kind), args.reach_steps)
                nearest = min((math.hypot(px - x, py - y) for px, py in run.looked), default=math.inf)
                results.append({"kind": kind, "goal": k, "band": band,
                                "pose": [round(x, 3), round(y, 3), round(yaw, 3)],
                                "nearest_look_m": round(nearest, 3), **judge(run, decisions, (x, y))})
    except CogmapError as exc:
        sys.stderr.write(f"cogmap bench picture_search: error: {exc}\n")
        return 2
    out: dict[str, Any] = {"world": world.name, "explore_steps": args.explore_steps, "summary": summary_of(results)}
    if args.verbose:
        out["goals"] = results
    sys.stdout.write(json.dumps(out) + "\n")
    return 0
