"""What one belief step changed, as a record the checkpoint journal appends, and how to replay it.

Pure: no I/O (``checkpoint`` writes and reads the bytes). ``step_delta`` turns a step (the belief
before, after, and the ``StepReport``) into a msgpack-able dict whose size depends on what the step
touched, not on the size of the map:

- the places created (pose, visited) and the places the step changed (visited flag, view counts:
  ``StepReport.changed_places``, a superset of what changed);
- the complete new transition rows of ``StepReport.changed_rows`` (empty: the row is gone);
- the novelty values that differ from before (an array diff: O(N) numpy, microseconds at 10,000
  places) and the array's new length;
- the visibility cells the sweep changed, found in the window the sweep can reach around the
  believed pose (the whole grid when it was created, moved or resized);
- the sparse posterior, the believed pose, the counters, the odometry reference, the frontier
  pairs chained in this step, and the adapter's sequence numbers.

``Replay`` holds a belief in mutable form, applies deltas in order and freezes the result into the
same ``Belief`` the service had: same places, rows, views, grid, novelty and posterior, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from services.belief.core import Belief, StepReport
from services.belief.graph import Cell, FloatArray, IntArray, PlaceMap, Row, cell_of, readonly
from services.belief.visibility import VisibilityGrid

Delta = dict[str, Any]
"""One step's changes (msgpack-able: ints, floats, bools, bytes, lists, dicts with str keys)."""

SWEEP_MARGIN_CELLS = 2
"""Cells added around the sweep's reach when looking for the cells it changed."""


def step_delta(before: Belief, after: Belief, report: StepReport, *, sweep_range_m: float | None,
               map_seq: int, state_seq: int) -> Delta:
    """The changes from ``before`` to ``after`` (one ``core.step``), for the journal.

    Args:
        before: The belief before the step.
        after: The belief after it.
        report: The step's report (changed places and rows).
        sweep_range_m: The lidar's range (``LaserScan.range_max_m``): the sweep changed cells within
            it of the believed pose only; None to compare the whole grid.
        map_seq: The adapter's ``MapUpdate`` sequence number after the step.
        state_seq: Its ``BeliefState`` sequence number.

    Returns:
        The delta; ``Replay.apply`` of it on ``before`` gives ``after``.
    """
    places, old_n = after.places, before.places.place_count
    n = places.place_count
    changed = sorted(set(report.changed_places) | set(range(old_n, n)))
    delta: Delta = {
        "map_seq": map_seq, "state_seq": state_seq, "last_step": after.last_step,
        "observations": after.observations, "view_count": after.view_count, "localised": after.localised,
        "believed": [after.believed_x_m, after.believed_y_m, after.believed_yaw_rad],
        "last_odom": list(after.last_odom) if after.last_odom is not None else None,
        "q_ids": after.q_ids.astype("<i8").tobytes(), "q_probs": after.q_probs.astype("<f8").tobytes(),
        "new_xy": np.ascontiguousarray(places.xy[old_n:n], dtype="<f8").tobytes(),
        "places": [[p, bool(places.visited[p]), [[v, c] for v, c in places.view_counts[p].items()]]
                   for p in changed],
        "rows": [[p, a, [[t, c] for t, c in places.row(p, a)]] for p, a in report.changed_rows],
    }
    if after.frontier_links is not before.frontier_links:
        delta["links"] = sorted(after.frontier_links - before.frontier_links)
    nov = _novelty_delta(before.novelty_m2, after.novelty_m2)
    if nov is not None:
        delta["novelty"] = nov
    grid = _grid_delta(before.grid, after.grid, after.believed_x_m, after.believed_y_m, sweep_range_m)
    if grid is not None:
        delta["grid"] = grid
    return delta


def _novelty_delta(old: FloatArray | None, new: FloatArray | None) -> dict[str, Any] | None:
    if new is None or new is old:
        return None
    length = len(new)
    if old is None:
        idx = np.arange(length, dtype=np.int64)
    else:
        k = min(len(old), length)
        same = (old[:k] == new[:k]) | (np.isnan(old[:k]) & np.isnan(new[:k]))
        idx = np.concatenate([np.flatnonzero(~same), np.arange(k, length)]).astype(np.int64)
    return {"length": length, "idx": idx.astype("<i8").tobytes(), "values": new[idx].astype("<f8").tobytes()}


def _grid_delta(old: VisibilityGrid | None, new: VisibilityGrid | None, x_m: float, y_m: float,
                sweep_range_m: float | None) -> dict[str, Any] | None:
    if new is None or new is old:
        return None
    if old is None or old.shape != new.shape or (old.origin_x_m, old.origin_y_m, old.cell_m) != (
            new.origin_x_m, new.origin_y_m, new.cell_m):
        return {"full": True, "shape": list(new.shape), "origin": [new.origin_x_m, new.origin_y_m],
                "cell_m": new.cell_m, "scans": new.scans, "seen": new.seen.tobytes(),
                "occ": new.occ.astype(np.int8).tobytes()}
    h, w = new.shape
    r0, r1, c0, c1 = 0, h, 0, w
    if sweep_range_m is not None:
        reach = int(math.ceil(sweep_range_m / new.cell_m)) + SWEEP_MARGIN_CELLS
        rr, cc, _ = new.cells(np.array([x_m]), np.array([y_m]))
        r0, r1 = max(0, int(rr[0]) - reach), min(h, int(rr[0]) + reach + 1)
        c0, c1 = max(0, int(cc[0]) - reach), min(w, int(cc[0]) + reach + 1)
    win = (slice(r0, r1), slice(c0, c1))
    moved = (old.seen[win] != new.seen[win]) | (old.occ[win] != new.occ[win])
    lr, lc = np.divmod(np.flatnonzero(moved), max(1, c1 - c0))  # raster order, as np.nonzero (several times faster)
    flat = ((lr + r0) * w + (lc + c0)).astype(np.int64)
    return {"full": False, "scans": new.scans, "idx": flat.astype("<i8").tobytes(),
            "seen": new.seen.reshape(-1)[flat].tobytes(), "occ": new.occ.reshape(-1)[flat].astype(np.int8).tobytes()}


@dataclass
class Replay:
    """A belief in mutable form: ``apply`` deltas to it, ``freeze`` it into a ``Belief``.

    Attributes:
        map_seq: The adapter's ``MapUpdate`` sequence number at the last delta.
        state_seq: Its ``BeliefState`` sequence number.
    """

    cell_m: float
    xy: list[tuple[float, float]]
    visited: list[bool]
    views: list[dict[int, float]]
    rows: list[dict[int, Row]]
    scalars: dict[str, Any]
    q_ids: IntArray
    q_probs: FloatArray
    novelty: FloatArray | None
    grid_seen: np.ndarray | None
    grid_occ: np.ndarray | None
    grid_meta: tuple[float, float, float, int] | None
    links: set[tuple[int, int]]
    map_seq: int = 0
    state_seq: int = 0

    @staticmethod
    def of(belief: Belief, *, map_seq: int, state_seq: int) -> Replay:
        """The mutable form of ``belief`` (copies everything)."""
        places = belief.places
        grid = belief.grid
        return Replay(
            cell_m=places.cell_m, xy=[(float(x), float(y)) for x, y in places.xy],
            visited=[bool(v) for v in places.visited], views=[dict(v) for v in places.view_counts],
            rows=[dict(r) for r in places.rows],
            scalars={"believed": (belief.believed_x_m, belief.believed_y_m, belief.believed_yaw_rad),
                     "localised": belief.localised, "last_step": belief.last_step,
                     "observations": belief.observations, "view_count": belief.view_count,
                     "last_odom": belief.last_odom},
            q_ids=np.array(belief.q_ids, dtype=np.int64), q_probs=np.array(belief.q_probs, dtype=np.float64),
            novelty=None if belief.novelty_m2 is None else np.array(belief.novelty_m2, dtype=np.float64),
            grid_seen=None if grid is None else np.array(grid.seen, dtype=bool),
            grid_occ=None if grid is None else np.array(grid.occ, dtype=np.int8),
            grid_meta=None if grid is None else (grid.origin_x_m, grid.origin_y_m, grid.cell_m, grid.scans),
            links=set(belief.frontier_links), map_seq=map_seq, state_seq=state_seq)

    def apply(self, delta: Mapping[str, Any]) -> None:
        """Apply one ``step_delta``.

        Raises:
            ValueError: The delta does not fit this belief (a place or cell out of range).
        """
        new_xy = np.frombuffer(delta["new_xy"], dtype="<f8").reshape(-1, 2)
        for x, y in new_xy:
            self.xy.append((float(x), float(y)))
            self.visited.append(False)
            self.views.append({})
            self.rows.append({})
        n = len(self.xy)
        for p, visited, counts in delta["places"]:
            if not 0 <= p < n:
                raise ValueError(f"delta names place {p}, the map has {n}")
            self.visited[p] = bool(visited)
            self.views[p] = {int(v): float(c) for v, c in counts}
        for p, a, pairs in delta["rows"]:
            if not 0 <= p < n:
                raise ValueError(f"delta names the row of place {p}, the map has {n}")
            row = tuple((int(t), float(c)) for t, c in pairs)
            if row:
                self.rows[p][int(a)] = row
            else:
                self.rows[p].pop(int(a), None)
        self.scalars = {"believed": tuple(float(v) for v in delta["believed"]), "localised": bool(delta["localised"]),
                        "last_step": int(delta["last_step"]), "observations": int(delta["observations"]),
                        "view_count": int(delta["view_count"]),
                        "last_odom": None if delta["last_odom"] is None else (
                            float(delta["last_odom"][0]), float(delta["last_odom"][1]),
                            float(delta["last_odom"][2]), int(delta["last_odom"][3]))}
        self.q_ids = np.frombuffer(delta["q_ids"], dtype="<i8").astype(np.int64)
        self.q_probs = np.frombuffer(delta["q_probs"], dtype="<f8").astype(np.float64)
        self.links.update((int(a), int(b)) for a, b in delta.get("links", ()))
        if "novelty" in delta:
            self._apply_novelty(delta["novelty"])
        if "grid" in delta:
            self._apply_grid(delta["grid"])
        self.map_seq, self.state_seq = int(delta["map_seq"]), int(delta["state_seq"])

    def _apply_novelty(self, nov: Mapping[str, Any]) -> None:
        length = int(nov["length"])
        out = np.full(length, np.nan)
        if self.novelty is not None:
            k = min(length, len(self.novelty))
            out[:k] = self.novelty[:k]
        idx = np.frombuffer(nov["idx"], dtype="<i8")
        if idx.size and (idx.min() < 0 or idx.max() >= length):
            raise ValueError(f"novelty delta out of range of its length {length}")
        out[idx] = np.frombuffer(nov["values"], dtype="<f8")
        self.novelty = out

    def _apply_grid(self, grid: Mapping[str, Any]) -> None:
        if grid["full"]:
            h, w = (int(v) for v in grid["shape"])
            self.grid_seen = np.frombuffer(grid["seen"], dtype=bool).reshape(h, w).copy()
            self.grid_occ = np.frombuffer(grid["occ"], dtype=np.int8).reshape(h, w).copy()
            ox, oy = grid["origin"]
            self.grid_meta = (float(ox), float(oy), float(grid["cell_m"]), int(grid["scans"]))
            return
        if self.grid_seen is None or self.grid_occ is None or self.grid_meta is None:
            raise ValueError("grid cells in a delta before any grid")
        idx = np.frombuffer(grid["idx"], dtype="<i8")
        if idx.size and (idx.min() < 0 or idx.max() >= self.grid_seen.size):
            raise ValueError("grid delta out of the grid")
        self.grid_seen.reshape(-1)[idx] = np.frombuffer(grid["seen"], dtype=bool)
        self.grid_occ.reshape(-1)[idx] = np.frombuffer(grid["occ"], dtype=np.int8)
        self.grid_meta = (*self.grid_meta[:3], int(grid["scans"]))

    def freeze(self) -> Belief:
        """The ``Belief`` this replay holds (new arrays, read-only)."""
        n = len(self.xy)
        cells: dict[Cell, tuple[int, ...]] = {}
        view_index: dict[int, tuple[int, ...]] = {}
        for p, (x, y) in enumerate(self.xy):
            cell = cell_of(x, y, self.cell_m)
            cells[cell] = cells.get(cell, ()) + (p,)
            for v in self.views[p]:
                view_index[v] = view_index.get(v, ()) + (p,)
        xy = np.array(self.xy, dtype=np.float64).reshape(n, 2)
        places = PlaceMap(xy=readonly(xy), visited=readonly(np.array(self.visited, dtype=bool)),
                          view_counts=tuple(dict(v) for v in self.views), rows=tuple(dict(r) for r in self.rows),
                          cells=cells, view_index=view_index, cell_m=self.cell_m)
        grid = None
        if self.grid_seen is not None and self.grid_occ is not None and self.grid_meta is not None:
            ox, oy, cell_m, scans = self.grid_meta
            grid = VisibilityGrid(seen=readonly(self.grid_seen.copy()), occ=readonly(self.grid_occ.copy()),
                                  origin_x_m=ox, origin_y_m=oy, cell_m=cell_m, scans=scans)
        s = self.scalars
        bx, by, byaw = s["believed"]
        return Belief(places=places, q_ids=readonly(self.q_ids.copy()), q_probs=readonly(self.q_probs.copy()),
                      believed_x_m=bx, believed_y_m=by, believed_yaw_rad=byaw, localised=s["localised"],
                      last_step=s["last_step"], observations=s["observations"], view_count=s["view_count"],
                      grid=grid, novelty_m2=None if self.novelty is None else readonly(self.novelty.copy()),
                      last_odom=s["last_odom"], frontier_links=frozenset(self.links))
