"""Chaos: kill each process of a running exploration with SIGKILL and measure how it recovers.

During one ``cogmap explore`` run, every ``--every`` decisions the next victim of
``simulator, perception, belief, planner, motion, router`` is killed. For each it reports the
recovery time (kill to its liveliness token back, and kill to the next decision: the loop
running again) and the places and views lost (the belief's counts before the kill against the
first ones after it). The run must still end normally.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from evaluation.explore import add_run_args, run_exploration
from evaluation.harness import Harness
from runtime.supervisor import Supervisor
from schemas.mission import MissionKind

VICTIMS = ("simulator", "perception", "belief", "planner", "motion", "router")


@dataclass
class Kill:
    """One kill and what followed."""

    victim: str
    at_step: int
    killed_at: float
    places_before: int
    views_before: int
    old_pid: int
    alive_after_s: float | None = None
    decision_after_s: float | None = None
    places_after: int | None = None
    views_after: int | None = None


@dataclass
class Chaos:
    """The kill schedule, driven from the harness loop."""

    every: int
    victims: tuple[str, ...] = VICTIMS
    kills: list[Kill] = field(default_factory=list)
    missions_after_complete: int = 0
    _next_at: int = 0
    _last_alive_check: float = 0.0
    _last_mission: float = 0.0
    _mission_wanted: bool = False

    def __call__(self, harness: Harness, supervisor: Supervisor) -> None:
        """One turn of the harness loop."""
        now = time.monotonic()
        record = harness.record
        if self._mission_wanted and now - self._last_mission > 0.5:
            harness.send_mission(MissionKind.EXPLORE)
            self._last_mission = now
            self._mission_wanted = False
            self.missions_after_complete += 1
        if harness.done_reason == "complete" and len(self.kills) < len(self.victims):
            # Exploration ended before every victim was killed: keep the loop turning with new missions.
            harness.done_reason = ""
            self._mission_wanted = True
        if self.kills and not self._recovered(self.kills[-1]):
            self._watch(self.kills[-1], harness, supervisor, now)
            if harness.done_reason in ("max_steps", "complete") and not self._recovered(self.kills[-1]):
                harness.done_reason = ""  # see the last victim come back before the run may end
                if now - self._last_mission > 2.0:
                    self._mission_wanted = True
            return
        if len(self.kills) >= len(self.victims):
            return
        if not self._next_at:
            self._next_at = record.steps + self.every
        if record.steps >= self._next_at and harness.belief is not None:
            victim = self.victims[len(self.kills)]
            child = supervisor.router if victim == "router" else supervisor.children.get(victim)
            if child is None or child.pid is None:
                return
            self.kills.append(Kill(victim, record.steps, now, harness.belief.place_count,
                                   harness.belief.view_count, child.pid))
            self._decisions_at_kill = record.steps
            os.kill(child.pid, signal.SIGKILL)
            self._next_at = 0

    @staticmethod
    def _recovered(kill: Kill) -> bool:
        return kill.alive_after_s is not None and kill.decision_after_s is not None and kill.places_after is not None

    def _watch(self, kill: Kill, harness: Harness, supervisor: Supervisor, now: float) -> None:
        if kill.alive_after_s is None and now - self._last_alive_check > 0.1:
            self._last_alive_check = now
            child = supervisor.router if kill.victim == "router" else supervisor.children[kill.victim]
            if child is not None and child.pid not in (None, kill.old_pid):
                expected = set(supervisor.children) if kill.victim == "router" else {kill.victim}
                if expected <= harness.bus.alive_services():
                    kill.alive_after_s = round(now - kill.killed_at, 3)
        if kill.decision_after_s is None and harness.record.steps > self._decisions_at_kill:
            kill.decision_after_s = round(now - kill.killed_at, 3)
        if kill.decision_after_s is not None and kill.places_after is None and harness.belief is not None \
                and harness.record.steps > self._decisions_at_kill:
            kill.places_after = harness.belief.place_count
            kill.views_after = harness.belief.view_count

    def report(self) -> dict[str, Any]:
        """Per victim: recovered, recovery times, places and views lost."""
        per = {}
        for k in self.kills:
            per[k.victim] = {
                "recovered": self._recovered(k), "at_step": k.at_step, "alive_after_s": k.alive_after_s,
                "decision_after_s": k.decision_after_s,
                "places_lost": max(0, k.places_before - k.places_after) if k.places_after is not None else None,
                "views_lost": max(0, k.views_before - (k.views_after or 0)) if k.views_after is not None else None,
            }
        for victim in self.victims:
            per.setdefault(victim, {"recovered": False, "at_step": None, "alive_after_s": None,
                                    "decision_after_s": None, "places_lost": None, "views_lost": None})
        return {
            "recovered": {v: per[v]["recovered"] for v in self.victims},
            "all_recovered": all(per[v]["recovered"] for v in self.victims),
            "places_lost": sum(p["places_lost"] or 0 for p in per.values()),
            "views_lost": sum(p["views_lost"] or 0 for p in per.values()),
            "per_service": per,
            "missions_after_complete": self.missions_after_complete,
        }


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap bench chaos``: print the kill-matrix JSON."""
    parser = argparse.ArgumentParser(prog="cogmap bench chaos", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.set_defaults(world="warehouse_small", max_steps=120, max_wall_s=300.0)
    parser.add_argument("--every", type=int, default=10, help="decisions between two kills")
    parser.add_argument("--victims", default=",".join(VICTIMS), help="comma-separated processes to kill, in order")
    parser.add_argument("--out", type=Path, default=Path("runs/chaos"), help="report folder of the run")
    parser.add_argument("--json", action="store_true", help="print JSON (the default and only format)")
    parser.add_argument("--quick", action="store_true", help="warehouse_mini, a kill every 2 decisions (tests)")
    args = parser.parse_args(argv)
    if args.quick:
        args.world, args.every = "warehouse_mini", 2
        args.max_steps = 2 * (len(args.victims.split(",")) + 4)
    victims = tuple(args.victims.split(","))
    unknown = set(victims) - set(VICTIMS)
    if unknown:
        parser.error(f"unknown victims {sorted(unknown)}; choose from {', '.join(VICTIMS)}")
    chaos = Chaos(every=args.every, victims=victims)
    metrics = run_exploration(args, args.out, show_progress=False, during=chaos)
    result = {**chaos.report(), "run": {k: metrics[k] for k in ("steps", "places", "views", "coverage_fraction",
                                                                 "distance_m", "interventions", "stall_kicks",
                                                                 "finished", "wall_s")}, "world": args.world}
    sys.stdout.write(json.dumps(result) + "\n")
    return 0
