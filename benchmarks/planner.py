"""``cogmap bench planner``: every decision mode as the planner service runs it, at 100, 1,000 and 10,000 places.

The maps are the belief's own, grown by an in-process exploration (``benchmarks.drive``: the
simulator's lidar, the belief and planner handlers). Once the map holds N places, the next
``--window`` steps are timed in four planner handlers side by side, each a ``PlannerHandler`` fed
the step's real ``MapUpdate`` and then its ``BeliefState`` (both timed: the service does both per
step, so map deltas and whatever they invalidate are paid for):

- ``explore_path``: the exploration's own planner (explore mission, path policies);
- ``known_path``: a reach mission to the view of the visited place farthest from the robot
  (the shortest known path);
- ``tree_search``: an explore mission with ``efe.explore_by_path = false`` (the expected-free-energy
  tree search with its value fields);
- ``relocalise``: an explore mission and the step's ``BeliefState`` made lost, its posterior spread
  over the robot's place and three visited places 2-6 m away (the entropy-reducing move).

Each decision's ``diagnostics.stage`` is checked against its mode (``stage_mismatches_at_N``).
Prints one JSON object: ``<mode>_ms_p50_at_N``, ``<mode>_ms_p99_at_N`` (wall),
``<mode>_cpu_ms_p50_at_N`` (process CPU time), and ``load_avg`` before and after. The default
world is ``campus`` (see ``cogmap bench belief``).

Targets (issue 14), every mode: p50 <= 10 ms and p99 <= 50 ms at 1,000 places; p99 <= 150 ms at 10,000.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from benchmarks.belief import parse_sets, percentile
from benchmarks.drive import ExploreDrive, bench_world, local_bus
from schemas.belief import BeliefState, MapUpdate, PlaceProbability
from schemas.mission import Mission, MissionKind
from schemas.planner import Decision
from services.belief.config import BeliefServiceConfig
from services.planner.adapter import PlannerHandler
from services.planner.config import PlannerConfig

MODES = ("explore_path", "known_path", "tree_search", "relocalise")


@dataclass
class Shadow:
    """A planner handler beside the exploration's, deciding in one mode on the same map deltas."""

    mode: str
    handler: PlannerHandler
    wall_ms: list[float] = field(default_factory=list)
    cpu_ms: list[float] = field(default_factory=list)
    mismatches: int = 0

    def feed(self, update: MapUpdate) -> None:
        """Apply a delta outside a timed window (keeps the mirror current)."""
        self.handler.handle(update)

    def decide(self, update: MapUpdate, state: BeliefState) -> None:
        """The service's step: the delta, then the decision; timed."""
        c0, t0 = time.process_time(), time.perf_counter()
        out = list(self.handler.handle(update)) + list(self.handler.handle(state))
        self.cpu_ms.append((time.process_time() - c0) * 1000.0)
        self.wall_ms.append((time.perf_counter() - t0) * 1000.0)
        decision = next((m for m in out if isinstance(m, Decision)), None)
        if decision is None or decision.diagnostics is None or decision.diagnostics.stage.value != self.mode:
            self.mismatches += 1


def lost_state(drive: ExploreDrive, state: BeliefState) -> BeliefState:
    """``state`` made lost: the posterior over the robot's place and three visited places 2-6 m away."""
    places = drive.belief.belief.places
    here = state.current_place_id
    xy = places.xy
    d = np.hypot(xy[:, 0] - xy[here, 0], xy[:, 1] - xy[here, 1])
    others = [int(i) for i in np.argsort(d) if 2.0 <= d[i] <= 6.0 and places.visited[i]][:: 3][:3]
    probs = [0.4, 0.3, 0.2, 0.1][: 1 + len(others)]
    top = [PlaceProbability(place_id=p, probability=q / sum(probs)) for p, q in zip([here, *others], probs,
                                                                                   strict=True)]
    return state.model_copy(update={"localised": False, "confidence": top[0].probability, "top_places": top,
                                    "learning_frozen": True})


def reach_mission(drive: ExploreDrive, state: BeliefState, mission_id: int) -> Mission:
    """A reach mission to the view of the visited place farthest from the robot."""
    places = drive.belief.belief.places
    visited = np.flatnonzero(places.visited)
    here = places.xy[state.current_place_id]
    far = int(visited[np.argmax(np.hypot(*(places.xy[visited] - here).T))])
    view_id, _ = places.best_view(far)
    return Mission(mission_id=mission_id, kind=MissionKind.REACH, goal_view_id=max(view_id, 0))


def run(world: str, sizes: Sequence[int], *, window: int, seed: int, max_steps: int,
        belief_overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Drive until each size, time ``window`` steps of every mode there; the JSON fields of ``main``."""
    drive = ExploreDrive(bench_world(world), seed=seed,
                         belief_config=BeliefServiceConfig(**(belief_overrides or {})))
    bus = local_bus(drive.belief)
    explore = Mission(mission_id=1, kind=MissionKind.EXPLORE)
    shadows = {mode: Shadow(mode, PlannerHandler(config, bus)) for mode, config in (
        ("known_path", PlannerConfig(seed=seed)),
        ("tree_search", PlannerConfig.model_validate({"seed": seed, "efe": {"explore_by_path": False}})),
        ("relocalise", PlannerConfig(seed=seed)))}
    for shadow in shadows.values():
        shadow.handler.handle(explore)
    result: dict[str, Any] = {"world": drive.world.name, "window": window, "load_avg_before": os.getloadavg()[0]}
    pending = sorted(sizes)
    while pending and len(drive.steps) < max_steps and not drive.done:
        drive.step()
        assert drive.last_update is not None and drive.last_state is not None
        for shadow in shadows.values():
            shadow.feed(drive.last_update)
        if drive.place_count < pending[0]:
            continue
        size = pending.pop(0)
        state = drive.last_state
        shadows["known_path"].handler.handle(reach_mission(drive, state, 2 + len(drive.steps)))
        for shadow in shadows.values():
            shadow.wall_ms, shadow.cpu_ms, shadow.mismatches = [], [], 0
        first = len(drive.steps)
        while len(drive.steps) < first + window and not drive.done:
            drive.step()
            update, state = drive.last_update, drive.last_state
            assert update is not None and state is not None
            for mode, shadow in shadows.items():
                shadow.decide(update, lost_state(drive, state) if mode == "relocalise" else state)
        own = drive.steps[first:]
        timings = {"explore_path": ([s.planner_ms for s in own], [s.planner_cpu_ms for s in own],
                                    sum(s.stage != "explore_path" for s in own))}
        timings.update({m: (s.wall_ms, s.cpu_ms, s.mismatches) for m, s in shadows.items()})
        for mode in MODES:
            wall, cpu, bad = timings[mode]
            result.update({f"{mode}_ms_p50_at_{size}": percentile(wall, 50),
                           f"{mode}_ms_p99_at_{size}": percentile(wall, 99),
                           f"{mode}_cpu_ms_p50_at_{size}": percentile(cpu, 50)})
            result[f"stage_mismatches_at_{size}"] = result.get(f"stage_mismatches_at_{size}", {}) | {mode: bad}
        result[f"places_window_{size}"] = [own[0].places, own[-1].places] if own else None
    result.update({"places_reached": drive.place_count, "steps": len(drive.steps),
                   "load_avg_after": os.getloadavg()[0]})
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object."""
    parser = argparse.ArgumentParser(prog="cogmap bench planner", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print only the JSON object (the default output)")
    parser.add_argument("--quick", action="store_true", help="100 and 1,000 places in a 2,000 m² warehouse, "
                        "20 steps each")
    parser.add_argument("--world", default="campus", help="campus (default), warehouse, office, house or a "
                        "shipped world")
    parser.add_argument("--sizes", default="100,1000,10000", help="comma-separated place counts")
    parser.add_argument("--window", type=int, default=100, help="steps timed at each size")
    parser.add_argument("--seed", type=int, default=0, help="simulator and planner seed")
    parser.add_argument("--max-steps", type=int, default=20_000, help="give up after this many steps")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                        help="belief parameter of the exploration, e.g. --set visibility_extent_m=300")
    args = parser.parse_args(argv)
    world, sizes, window = args.world, [int(s) for s in args.sizes.split(",")], args.window
    if args.quick:
        world, sizes, window = "warehouse", [100, 1000], 20
    result = run(world, sizes, window=window, seed=args.seed, max_steps=args.max_steps,
                 belief_overrides=parse_sets(args.sets))
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
