"""Chaos: kill each process of a running exploration with SIGKILL and measure how it recovers.

During one ``cogmap explore`` run the victims (``simulator, perception, belief, motion, router,
planner`` by default: a restarted planner reloads the belief's map snapshot, whose novelty is exact
where the deltas it had were up to ``novelty_publish_delta_m2`` stale per step, and it may then find
the exploration complete at once, so it goes last) are killed one after the other at decisions
``--first``, ``--first + --every``, ..., spread over the run before it completes (a kill is never
made after the planner said the exploration is complete: the run is not prolonged to make room for
one). For each kill it reports the recovery time (kill to the victim's liveliness token back, and
kill to the next decision) and what was lost, **by identity**: right before the kill the belief's
whole map (``MapSnapshot``: every place id with its pose) and perception's view memory
(``ViewDigests``: every view id with the SHA-256 of its data) are read, and again once the victim is
back. A place or view that is gone, or whose id now holds another pose or other data, is lost; so a
wiped map that grows again, or a perception that restarts empty, cannot read "0 lost". The run must
still end normally.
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
from schemas.belief import MapSnapshot, MapSnapshotRequest
from schemas.perception import ViewDigestRequest, ViewDigests

VICTIMS = ("simulator", "perception", "belief", "motion", "router", "planner")
POSE_TOLERANCE_M = 1e-6
"""A place whose pose moved more than this across a kill is another place under the same id."""
MEASURE_AFTER_COMPLETE_S = 30.0
"""How long a run that completed is held to see the last victim back (no new mission is sent)."""


@dataclass(frozen=True)
class Identity:
    """What the run knows, by id: every place's pose (believed frame) and every view's digest."""

    places: dict[int, tuple[float, float]]
    views: dict[int, str]

    @classmethod
    def of(cls, snapshot: MapSnapshot, digests: ViewDigests) -> Identity:
        """From the belief's snapshot and perception's digests."""
        return cls({p.place_id: (p.x_m, p.y_m) for p in snapshot.places}, {v.view_id: v.sha256 for v in digests.views})


def losses(before: Identity, after: Identity) -> dict[str, int]:
    """What of ``before`` is not in ``after`` as it was: places and views gone, or changed under their id.

    Examples:
        >>> a = Identity({0: (0.0, 0.0), 1: (0.65, 0.0)}, {0: "aa"})
        >>> losses(a, Identity({0: (0.0, 0.0), 1: (0.65, 0.0), 2: (1.3, 0.0)}, {0: "aa", 1: "bb"}))
        {'places_lost': 0, 'places_moved': 0, 'views_lost': 0, 'views_changed': 0}
        >>> losses(a, Identity({0: (0.0, 0.0), 1: (0.0, 0.65)}, {}))  # a wiped map re-grown, views gone
        {'places_lost': 0, 'places_moved': 1, 'views_lost': 1, 'views_changed': 0}
    """
    moved = sum(1 for pid, (x, y) in before.places.items() if pid in after.places
                and max(abs(after.places[pid][0] - x), abs(after.places[pid][1] - y)) > POSE_TOLERANCE_M)
    return {"places_lost": sum(1 for pid in before.places if pid not in after.places), "places_moved": moved,
            "views_lost": sum(1 for vid in before.views if vid not in after.views),
            "views_changed": sum(1 for vid, d in before.views.items() if vid in after.views and after.views[vid] != d)}


@dataclass
class Kill:
    """One kill and what followed."""

    victim: str
    at_step: int
    killed_at: float
    old_pid: int
    before: Identity
    decisions_at_kill: int
    alive_after_s: float | None = None
    decision_after_s: float | None = None
    lost: dict[str, int] | None = None

    @property
    def recovered(self) -> bool:
        """Back on the bus and its map and views read again."""
        return self.alive_after_s is not None and self.lost is not None


@dataclass
class Chaos:
    """The kill schedule, driven from the harness loop (``run_exploration(during=...)``)."""

    every: int
    first: int = 3
    victims: tuple[str, ...] = VICTIMS
    kills: list[Kill] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    _last_check: float = 0.0
    _held_reason: str = ""
    _held_since: float = 0.0

    def due_step(self, k: int) -> int:
        """The decision at which victim ``k`` is killed."""
        return self.first + k * self.every

    def __call__(self, harness: Harness, supervisor: Supervisor) -> None:
        """One turn of the harness loop."""
        now = time.monotonic()
        pending = self.kills[-1] if self.kills and not self.kills[-1].recovered else None
        if harness.done_reason and pending is not None and not self._held_reason:
            self._held_reason, self._held_since = harness.done_reason, now  # see the victim back first
            harness.done_reason = ""
        if pending is not None:
            if now - self._last_check > 0.2:
                self._last_check = now
                self._watch(pending, harness, supervisor, now)
            if self._held_reason and (pending.recovered or now - self._held_since > MEASURE_AFTER_COMPLETE_S):
                harness.done_reason, self._held_reason = self._held_reason, ""
            return
        if self._held_reason:
            harness.done_reason, self._held_reason = self._held_reason, ""
        k = len(self.kills)
        if k >= len(self.victims) or harness.done_reason or harness.record.steps < self.due_step(k):
            return
        victim = self.victims[k]
        child = supervisor.router if victim == "router" else supervisor.children.get(victim)
        if child is None or child.pid is None:
            return
        before = self.identity(harness)
        if before is None:
            return  # the belief or perception did not answer: try at the next turn
        self.kills.append(Kill(victim, harness.record.steps, time.monotonic(), child.pid, before,
                               harness.record.steps))
        os.kill(child.pid, signal.SIGKILL)

    @staticmethod
    def identity(harness: Harness) -> Identity | None:
        """The run's places and views now, or None if the belief or perception does not answer."""
        snapshot = harness.bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=5.0)
        digests = harness.bus.query(ViewDigestRequest(), ViewDigests, timeout_s=5.0)
        return Identity.of(snapshot, digests) if snapshot is not None and digests is not None else None

    def _watch(self, kill: Kill, harness: Harness, supervisor: Supervisor, now: float) -> None:
        if kill.alive_after_s is None:
            child = supervisor.router if kill.victim == "router" else supervisor.children[kill.victim]
            if child is not None and child.pid not in (None, kill.old_pid):
                expected = set(supervisor.children) if kill.victim == "router" else {kill.victim}
                if expected <= harness.bus.alive_services():
                    kill.alive_after_s = round(now - kill.killed_at, 3)
        if kill.decision_after_s is None and harness.record.steps > kill.decisions_at_kill:
            kill.decision_after_s = round(now - kill.killed_at, 3)
        if kill.alive_after_s is not None and kill.lost is None and (
                kill.decision_after_s is not None or self._held_reason):
            after = self.identity(harness)
            if after is not None:
                kill.lost = losses(kill.before, after)

    def report(self) -> dict[str, Any]:
        """Per victim: killed, recovered, recovery times, places and views lost by identity."""
        per: dict[str, dict[str, Any]] = {}
        for k in self.kills:
            per[k.victim] = {"killed": True, "recovered": k.recovered, "at_step": k.at_step,
                             "alive_after_s": k.alive_after_s, "decision_after_s": k.decision_after_s,
                             "places_before": len(k.before.places), "views_before": len(k.before.views),
                             **(k.lost or {})}
        for victim in self.victims:
            per.setdefault(victim, {"killed": False, "recovered": False, "at_step": None})
        totals = {key: sum(p.get(key, 0) for p in per.values())
                  for key in ("places_lost", "places_moved", "views_lost", "views_changed")}
        return {
            "recovered": {v: per[v]["recovered"] for v in self.victims},
            "all_recovered": all(per[v]["recovered"] for v in self.victims),
            "killed_before_complete": sum(p["killed"] for p in per.values()),
            **totals, "lost_total": sum(totals.values()),
            "per_service": per,
        }


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap bench chaos``: print the kill-matrix JSON."""
    parser = argparse.ArgumentParser(prog="cogmap bench chaos", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.set_defaults(world="warehouse_small", max_steps=120, max_wall_s=600.0)
    parser.add_argument("--first", type=int, default=2, help="decision of the first kill (default 2)")
    parser.add_argument("--every", type=int, default=3, help="decisions between two kills (default 3)")
    parser.add_argument("--victims", default=",".join(VICTIMS), help="comma-separated processes to kill, in order")
    parser.add_argument("--out", type=Path, default=Path("runs/chaos"), help="report folder of the run")
    parser.add_argument("--json", action="store_true", help="print JSON (the default and only format)")
    parser.add_argument("--quick", action="store_true", help="warehouse_mini, a kill every 2 decisions (tests)")
    args = parser.parse_args(argv)
    if args.quick:
        args.world, args.first, args.every = "warehouse_mini", 1, 2
    victims = tuple(args.victims.split(","))
    unknown = set(victims) - set(VICTIMS)
    if unknown:
        parser.error(f"unknown victims {sorted(unknown)}; choose from {', '.join(VICTIMS)}")
    if args.every < 1 or args.first < 0:
        parser.error("--every must be at least 1 and --first at least 0")
    chaos = Chaos(every=args.every, first=args.first, victims=victims)
    metrics = run_exploration(args, args.out, show_progress=False, during=chaos)
    result = {**chaos.report(), "run": {k: metrics[k] for k in ("steps", "places", "views", "coverage_fraction",
                                                                 "distance_m", "interventions", "stall_kicks",
                                                                 "finished", "wall_s")}, "world": args.world}
    sys.stdout.write(json.dumps(result) + "\n")
    return 0
