"""What ``cogmap view`` draws: the bus messages of a run folded into versioned parts (pure state, no I/O).

``ViewModel`` holds the place graph (``MapUpdate`` deltas on top of a ``MapSnapshot``), the belief's
occupancy grid, the believed and true poses with their trails, coverage, and the last decisions with
their expected-free-energy terms. It holds no bus, socket or clock; each part carries a version so a
client is sent only what changed. ``evaluation.view`` serves it.
"""

from __future__ import annotations

import base64
import math
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from schemas.base import Message
from schemas.belief import BeliefState, EdgeInfo, MapSnapshot, MapUpdate, OccupancyGrid, PlaceInfo
from schemas.planner import Decision
from schemas.simulator import TruthState
from worlds.maps import World

PARTS = ("world", "map", "grid", "pose", "decisions")


MAX_WORLD_PX = 1500  # a larger world map is reduced by block maximum before it is sent


def world_part(world: World) -> dict[str, Any]:
    """The world map as the page draws it: one byte per cell, 0 free, 1 solid, 2 solid above the lidar.

    Rows run from the highest y down (image order, as ``World.solid``); a map larger than
    ``MAX_WORLD_PX`` on a side is reduced by an integer factor, keeping every solid cell.
    """
    cells = np.where(world.solid, 1, np.where(world.tall_solid, 2, 0)).astype(np.uint8)
    factor = max(1, math.ceil(max(cells.shape) / MAX_WORLD_PX))
    if factor > 1:
        rows, cols = (math.ceil(n / factor) * factor for n in cells.shape)
        padded = np.zeros((rows, cols), np.uint8)
        padded[: cells.shape[0], : cells.shape[1]] = cells
        blocks = padded.reshape(rows // factor, factor, cols // factor, factor)
        solid = (blocks == 1).any(axis=(1, 3))
        tall = (blocks == 2).any(axis=(1, 3))
        cells = np.where(solid, 1, np.where(tall, 2, 0)).astype(np.uint8)
        # the padding was added at the bottom: the origin stays the lower-left corner of the padded map
        origin_y = world.origin_y_m - (rows - world.shape[0]) * world.resolution_m
    else:
        origin_y = world.origin_y_m
    return {"name": world.name, "origin": [world.origin_x_m, origin_y], "cell_m": world.resolution_m * factor,
            "width": int(cells.shape[1]), "height": int(cells.shape[0]),
            "data": base64.b64encode(np.ascontiguousarray(cells).tobytes()).decode()}


def grid_part(grid: OccupancyGrid) -> dict[str, Any]:
    """The belief's occupancy grid for the page (bytes as sent: 255 unknown, 0 free, 100 occupied)."""
    return {"step": grid.step, "origin": [grid.origin_x_m, grid.origin_y_m], "cell_m": grid.cell_m,
            "width": grid.width_cells, "height": grid.height_cells, "data": base64.b64encode(grid.data).decode()}


def _place_row(p: PlaceInfo) -> list[Any]:
    return [p.place_id, round(p.x_m, 3), round(p.y_m, 3), p.visited, p.view_id,
            None if p.novelty_m2 is None else round(p.novelty_m2, 2)]


@dataclass
class _Trail:
    """A polyline that grows by a point each time the pose moved at least ``step_m``."""

    step_m: float
    points: list[tuple[float, float]] = field(default_factory=list)

    def add(self, x_m: float, y_m: float) -> None:
        if not self.points or math.hypot(x_m - self.points[-1][0], y_m - self.points[-1][1]) >= self.step_m:
            self.points.append((round(x_m, 3), round(y_m, 3)))


class ViewModel:
    """What the page shows, folded from bus messages. Thread-safe; no bus, socket or clock.

    Args:
        world: The world map to draw under everything, or None (the belief's grid is drawn instead).
        decisions_kept: How many of the last decisions are shown.
        candidates_kept: How many candidates of each decision are shown (best value first).
        trail_step_m: Spacing of trail points, metres.
    """

    def __init__(self, world: World | None = None, *, decisions_kept: int = 8, candidates_kept: int = 6,
                 trail_step_m: float = 0.05):
        self.lock = threading.Lock()
        self.versions: dict[str, int] = dict.fromkeys(PARTS, 0)
        self.world = world_part(world) if world is not None else None
        if self.world is not None:
            self.versions["world"] = 1
        self.decisions_kept = decisions_kept
        self.candidates_kept = candidates_kept
        self.places: dict[int, PlaceInfo] = {}
        self.rows: dict[tuple[int, int], list[EdgeInfo]] = {}
        self.map_seq: int | None = None
        self.grid: dict[str, Any] | None = None
        self.truth: TruthState | None = None
        self.belief: BeliefState | None = None
        self.decisions: list[Decision] = []
        self.true_trail = _Trail(trail_step_m)
        self.believed_trail = _Trail(trail_step_m)
        self.run = 0  # bumped when a new run starts in the same key space (trails are cleared)

    def _bump(self, *names: str) -> None:
        for name in names:
            self.versions[name] += 1

    def on_message(self, msg: Message) -> bool:
        """Fold one message in; True when the map needs a snapshot (a missed or out-of-order delta)."""
        with self.lock:
            match msg:
                case TruthState():
                    self._on_truth(msg)
                case BeliefState():
                    self.belief = msg
                    self.believed_trail.add(msg.believed.x_m, msg.believed.y_m)
                    self._bump("pose")
                    return self.map_seq is not None and msg.map_seq > self.map_seq
                case MapUpdate():
                    return self._on_map_update(msg)
                case MapSnapshot():
                    self._on_snapshot(msg)
                case OccupancyGrid():
                    self.grid = grid_part(msg)
                    self._bump("grid")
                case Decision():
                    self.decisions = [*self.decisions[-(self.decisions_kept - 1):], msg]
                    self._bump("decisions")
        return False

    def _on_truth(self, t: TruthState) -> None:
        old = self.truth
        if old is not None and ((t.start_x_m, t.start_y_m, t.start_yaw_rad) !=
                                (old.start_x_m, old.start_y_m, old.start_yaw_rad) or t.tick + 100 < old.tick):
            self.true_trail.points.clear()
            self.believed_trail.points.clear()
            self.run += 1
        self.truth = t
        self.true_trail.add(t.true_x_m, t.true_y_m)
        self._bump("pose")

    def _on_map_update(self, m: MapUpdate) -> bool:
        if m.seq == 1 and self.map_seq is not None and self.map_seq > 1:  # the belief started afresh
            self.places.clear()
            self.rows.clear()
        elif self.map_seq is not None and m.seq <= self.map_seq:
            return False  # a repeat, or older than the snapshot we hold
        gap = self.map_seq is not None and m.seq not in (1, self.map_seq + 1)
        self._apply(m.places, m.edges)
        self.map_seq = m.seq
        return gap

    def _on_snapshot(self, s: MapSnapshot) -> None:
        """Replace the map (deltas after ``s.seq`` apply on top; a missing one asks again)."""
        self.places.clear()
        self.rows.clear()
        self._apply(s.places, s.edges)
        self.map_seq = s.seq

    def _apply(self, places: list[PlaceInfo], edges: list[EdgeInfo]) -> None:
        for p in places:
            self.places[p.place_id] = p
        changed: dict[tuple[int, int], list[EdgeInfo]] = {}
        for e in edges:
            changed.setdefault((e.from_place_id, e.action), []).append(e)
        self.rows.update(changed)
        self._bump("map")

    def part(self, name: str) -> dict[str, Any] | None:
        """The current content of one part (None while it has none)."""
        with self.lock:
            if name == "world":
                return self.world
            if name == "grid":
                return self.grid
            if name == "map":
                return self._map_part()
            if name == "pose":
                return self._pose_part()
            if name == "decisions":
                return {"decisions": [self._decision_row(d) for d in self.decisions]}
        raise KeyError(name)

    def trails(self, true_from: int, believed_from: int) -> dict[str, Any]:
        """Trail points from the given indices on (a client keeps what it was sent)."""
        with self.lock:
            return {"run": self.run, "true_from": true_from, "true": self.true_trail.points[true_from:],
                    "believed_from": believed_from, "believed": self.believed_trail.points[believed_from:]}

    def trail_lengths(self) -> tuple[int, int, int]:
        """``(run, true points, believed points)``."""
        with self.lock:
            return self.run, len(self.true_trail.points), len(self.believed_trail.points)

    def _map_part(self) -> dict[str, Any]:
        best: dict[tuple[int, int], float] = {}
        for row in self.rows.values():
            for e in row:
                if e.to_place_id >= 0 and e.to_place_id != e.from_place_id:
                    pair = (min(e.from_place_id, e.to_place_id), max(e.from_place_id, e.to_place_id))
                    best[pair] = max(best.get(pair, 0.0), e.probability)
        edges = [[a, b, round(p, 3)] for (a, b), p in sorted(best.items())
                 if p > 0.05 and a in self.places and b in self.places]
        return {"seq": self.map_seq, "places": [_place_row(p) for p in self.places.values()], "edges": edges}

    def _pose_part(self) -> dict[str, Any]:
        t, b = self.truth, self.belief
        out: dict[str, Any] = {"run": self.run, "truth": None, "belief": None}
        if t is not None:
            out["truth"] = {"tick": t.tick, "sim_time_s": round(t.sim_time_s, 2), "distance_m": round(t.distance_m, 2),
                            "coverage": round(t.coverage_fraction, 4), "contacts": t.contacts,
                            "pose": [round(t.true_x_m, 3), round(t.true_y_m, 3), round(t.true_yaw_rad, 3)],
                            "start": [t.start_x_m, t.start_y_m, t.start_yaw_rad]}
        if b is not None:
            out["belief"] = {"step": b.step, "place_id": b.current_place_id, "localised": b.localised,
                             "confidence": round(b.confidence, 3), "places": b.place_count, "views": b.view_count,
                             "pose": [round(b.believed.x_m, 3), round(b.believed.y_m, 3),
                                      round(b.believed.yaw_rad, 3)]}
        return out

    def _decision_row(self, d: Decision) -> dict[str, Any]:
        best = sorted(d.candidates, key=lambda c: c.value, reverse=True)[: self.candidates_kept]
        return {"step": d.step, "mode": d.mode.value, "action": d.action, "target": d.target_place_id,
                "done": d.done, "reason": d.reason, "latency_ms": round(d.latency_ms, 1),
                "candidates": [{"action": c.action, "target": c.target_place_id, "info_gain": round(c.info_gain, 3),
                                "utility": round(c.utility, 3), "collision_cost": round(c.collision_cost, 3),
                                "value": round(c.value, 3), "visits": c.visits, "probability": round(c.probability, 3)}
                               for c in best]}

    def state(self) -> dict[str, Any]:
        """Every part at once (``/state.json``), trails included."""
        out: dict[str, Any] = {name: self.part(name) for name in PARTS}
        out["trails"] = self.trails(0, 0)
        return out
