"""Observations with real lidar sweeps, recorded once per test session from an in-process exploration.

``benchmarks.drive.ExploreDrive`` on ``warehouse_mini``: the simulator's 360-beam lidar, the belief
and planner handlers; what the belief received is kept, so tests can feed the very same stream to
other belief handlers (with and without checkpoints, old and new code paths).
"""

from __future__ import annotations

from functools import cache

from benchmarks.drive import ExploreDrive, bench_world
from schemas.base import Message
from schemas.perception import Observation
from services.belief.core import Belief


@cache
def recorded(steps: int = 40, world: str = "warehouse_mini", seed: int = 1) -> tuple[Observation, ...]:
    """The first ``steps`` observations of an exploration of ``world``."""
    seen: list[Observation] = []
    original = ExploreDrive._observe

    drive = ExploreDrive(bench_world(world), seed=seed)

    def keep(self: ExploreDrive) -> Observation:
        obs = original(self)
        seen.append(obs)
        return obs

    drive._observe = keep.__get__(drive)  # type: ignore[method-assign]
    while len(seen) < steps and not drive.done:
        drive.step()
    return tuple(seen)


def same_belief(a: Belief, b: Belief) -> list[str]:
    """Every way two beliefs differ (empty when they are the same, bit for bit)."""
    import numpy as np

    out: list[str] = []
    pa, pb = a.places, b.places
    if pa.place_count != pb.place_count:
        return [f"place count {pa.place_count} != {pb.place_count}"]
    checks = {
        "xy": np.array_equal(pa.xy, pb.xy), "visited": np.array_equal(pa.visited, pb.visited),
        "views": [dict(v) for v in pa.view_counts] == [dict(v) for v in pb.view_counts],
        "view order": [list(v) for v in pa.view_counts] == [list(v) for v in pb.view_counts],
        "rows": [dict(r) for r in pa.rows] == [dict(r) for r in pb.rows],
        "cells": dict(pa.cells) == dict(pb.cells),
        "view index": {k: set(v) for k, v in pa.view_index.items()} == {k: set(v) for k, v in pb.view_index.items()},
        "q_ids": np.array_equal(a.q_ids, b.q_ids), "q_probs": np.array_equal(a.q_probs, b.q_probs),
        "pose": (a.believed_x_m, a.believed_y_m, a.believed_yaw_rad) == (b.believed_x_m, b.believed_y_m,
                                                                        b.believed_yaw_rad),
        "flags": (a.localised, a.last_step, a.observations, a.view_count, a.last_odom) == (
            b.localised, b.last_step, b.observations, b.view_count, b.last_odom),
        "links": a.frontier_links == b.frontier_links,
        "novelty": (a.novelty_m2 is None) == (b.novelty_m2 is None) and (
            a.novelty_m2 is None or b.novelty_m2 is None
            or np.array_equal(a.novelty_m2, b.novelty_m2, equal_nan=True)),
        "grid": (a.grid is None) == (b.grid is None) and (
            a.grid is None or b.grid is None or (
                np.array_equal(a.grid.seen, b.grid.seen) and np.array_equal(a.grid.occ, b.grid.occ)
                and (a.grid.origin_x_m, a.grid.origin_y_m, a.grid.cell_m, a.grid.scans)
                == (b.grid.origin_x_m, b.grid.origin_y_m, b.grid.cell_m, b.grid.scans))),
    }
    out.extend(name for name, ok in checks.items() if not ok)
    return out


def messages_of(handler_out: object) -> list[Message]:
    """A handler's output as a list."""
    return list(handler_out)  # type: ignore[call-overload]
