"""The planner's mirror of the belief's cognitive map, built from ``MapUpdate`` and ``MapSnapshot``.

Pure: no bus, clock or logging. ``PlaceGraph`` is the one mutable structure of the planner core:
``apply_update`` changes it in place (O(size of the delta)), ``from_snapshot`` builds a new one, and every other
function only reads it. Places are stored at dense indices (``index_of``); transition rows twice:
as a dict of small tuples, which the tree search walks in Python, and as fixed-width numpy arrays
(``row_to``, ``row_p``, shape ``(capacity, action_count, MAX_OUTCOMES)``), which the vectorised
graph fields read without a Python loop over places.

Outcome codes in rows: ``>= 0`` a place index, ``BLOCKED`` (-1) the move fails and the robot stays.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from schemas.belief import EdgeInfo, MapSnapshot, MapUpdate, PlaceInfo
from schemas.geometry import sector_step
from schemas.robot import RobotBody
from services.planner.errors import UnknownPlace

BLOCKED = -1
"""Outcome code of a failed move (``EdgeInfo.to_place_id == -1``)."""
STANDING_M = 0.2
"""A place this close to the believed pose is where the robot stands (motion's tolerance is 0.15 m):
no move goes there, and its look is the robot's own (``policies.plan_explore_path``, ``picture.search_bonus``)."""
EMPTY = -2
"""Filler of unused outcome slots in ``row_to``."""
MAX_OUTCOMES = 8
"""Outcomes kept per row (the most likely ones, renormalised)."""
ROW_LOG = 64
"""Updates whose changed rows ``changed_sources`` remembers."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class Row:
    """One transition distribution P(outcome | place, action).

    Attributes:
        outcomes: Place indices or ``BLOCKED``, most likely first.
        probabilities: Same length, sums to 1.
        cumulative: Running sum of ``probabilities`` (for sampling).
        entropy_nats: Entropy of the distribution.
        block_probability: P(BLOCKED).
    """

    outcomes: tuple[int, ...]
    probabilities: tuple[float, ...]
    cumulative: tuple[float, ...]
    entropy_nats: float
    block_probability: float


def make_row(outcomes: list[int], probabilities: list[float]) -> Row | None:
    """A normalised ``Row`` of the ``MAX_OUTCOMES`` most likely outcomes, or None if all are 0.

    Duplicated outcomes are summed.
    """
    merged: dict[int, float] = defaultdict(float)
    for o, p in zip(outcomes, probabilities, strict=True):
        if p > 0:
            merged[o] += p
    items = sorted(merged.items(), key=lambda kv: (-kv[1], kv[0]))[:MAX_OUTCOMES]
    total = sum(p for _, p in items)
    if total <= 0:
        return None
    outs = tuple(o for o, _ in items)
    probs = tuple(p / total for _, p in items)
    cum: list[float] = []
    acc = 0.0
    for p in probs:
        acc += p
        cum.append(acc)
    cum[-1] = 1.0
    entropy = -sum(p * math.log(p) for p in probs if p > 0)
    block = sum(p for o, p in zip(outs, probs, strict=True) if o == BLOCKED)
    return Row(outs, probs, tuple(cum), entropy, block)


class PlaceGraph:
    """Places and transition rows of the belief's map, at dense indices.

    Attributes:
        action_count: Number of actions (yaw sectors + STAY, the last).
        seq: ``MapUpdate.seq`` the mirror is at; -1 when empty.
        version: Bumped on every change (cache key of derived fields).
        step_m: Length of one move (from the snapshot, else the configured one).
        influence_radius_m: Minimum distance between places (from the snapshot).
        place_ids: ``place_ids[i]`` is the belief's id of index ``i``.
        rows: ``(index, action) -> Row`` for every known row.
        novelty_m2: Expected novelty by index (``PlaceInfo.novelty_m2``), m², NaN where the belief gave none.
        derived: Structures derived from the rows and kept up to date from the deltas
            (``goal_field``'s confident rows), by key.
    """

    def __init__(self, action_count: int, *, step_m: float = RobotBody().step_m, influence_radius_m: float = 0.5,
                 capacity: int = 64) -> None:
        if action_count < 2:
            raise ValueError(f"action_count must be at least 2 (sectors + STAY), got {action_count}")
        self.action_count = action_count
        self.seq = -1
        self.version = 0
        self.step_m = step_m
        self.influence_radius_m = influence_radius_m
        self.place_ids: list[int] = []
        self._index: dict[int, int] = {}
        self.rows: dict[tuple[int, int], Row] = {}
        self._cap = 0
        self.x_m = np.zeros(0)
        self.y_m = np.zeros(0)
        self.visited = np.zeros(0, dtype=bool)
        self.view_id = np.zeros(0, dtype=np.int64)
        self.view_confidence = np.zeros(0)
        self.novelty_m2 = np.zeros(0)
        self.row_to = np.zeros((0, action_count, MAX_OUTCOMES), dtype=np.int64)
        self.row_p = np.zeros((0, action_count, MAX_OUTCOMES))
        self.derived: dict[object, object] = {}
        self._row_log: list[tuple[int, IntArray]] = []
        self._grow(capacity)

    @property
    def size(self) -> int:
        """Number of places."""
        return len(self.place_ids)

    @property
    def stay_action(self) -> int:
        """Index of STAY (the last action)."""
        return self.action_count - 1

    def index_of(self, place_id: int) -> int:
        """Dense index of ``place_id``.

        Raises:
            UnknownPlace: The mirror has no such place.
        """
        try:
            return self._index[place_id]
        except KeyError:
            raise UnknownPlace(f"place {place_id} is not in the planner's map ({self.size} places)") from None

    def has_place(self, place_id: int) -> bool:
        """Whether ``place_id`` is in the mirror."""
        return place_id in self._index

    def row(self, index: int, action: int) -> Row | None:
        """The row of ``(index, action)``, None when unknown."""
        return self.rows.get((index, action))

    def _grow(self, needed: int) -> None:
        if needed <= self._cap:
            return
        cap = max(needed, 2 * self._cap, 64)
        n = self._cap

        def extend(a: np.ndarray, fill: float | int | bool) -> np.ndarray:
            out = np.full((cap, *a.shape[1:]), fill, dtype=a.dtype)
            out[:n] = a[:n]
            return out

        self.x_m = extend(self.x_m, 0.0)
        self.y_m = extend(self.y_m, 0.0)
        self.visited = extend(self.visited, False)
        self.view_id = extend(self.view_id, -1)
        self.view_confidence = extend(self.view_confidence, 0.0)
        self.novelty_m2 = extend(self.novelty_m2, np.nan)
        self.row_to = extend(self.row_to, EMPTY)
        self.row_p = extend(self.row_p, 0.0)
        self._cap = cap

    def _ensure(self, place_id: int) -> int:
        index = self._index.get(place_id)
        if index is None:
            index = len(self.place_ids)
            self._grow(index + 1)
            self.place_ids.append(place_id)
            self._index[place_id] = index
        return index

    def _set_place(self, place: PlaceInfo) -> None:
        i = self._ensure(place.place_id)
        self.x_m[i] = place.x_m
        self.y_m[i] = place.y_m
        self.visited[i] = place.visited
        self.view_id[i] = place.view_id
        self.view_confidence[i] = place.view_confidence
        self.novelty_m2[i] = np.nan if place.novelty_m2 is None else place.novelty_m2

    def changed_sources(self, since_version: int) -> IntArray | None:
        """Indices whose rows changed after ``since_version`` (None when the log does not go back that far).

        Derived structures (``goal_field.confident_graph``'s rows) update only these.
        """
        if since_version == self.version:
            return np.zeros(0, dtype=np.int64)
        if not self._row_log or self._row_log[0][0] > since_version + 1:
            return None
        parts = [changed for version, changed in self._row_log if version > since_version]
        return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)

    def _log_rows(self, changed: set[int]) -> None:
        self._row_log.append((self.version, np.fromiter(changed, dtype=np.int64, count=len(changed))))
        if len(self._row_log) > ROW_LOG:
            del self._row_log[0]

    def _set_rows(self, edges: list[EdgeInfo]) -> set[int]:
        grouped: dict[tuple[int, int], tuple[list[int], list[float]]] = {}
        for e in edges:
            if e.action >= self.action_count:
                continue
            outs, probs = grouped.setdefault((e.from_place_id, e.action), ([], []))
            outs.append(BLOCKED if e.to_place_id < 0 else self._ensure(e.to_place_id))
            probs.append(e.probability)
        for (from_id, action), (outs, probs) in grouped.items():
            i = self._ensure(from_id)
            row = make_row(outs, probs)
            self.row_to[i, action] = EMPTY
            self.row_p[i, action] = 0.0
            if row is None:
                self.rows.pop((i, action), None)
                continue
            self.rows[(i, action)] = row
            k = len(row.outcomes)
            self.row_to[i, action, :k] = row.outcomes
            self.row_p[i, action, :k] = row.probabilities
        return {self._index[from_id] for from_id, _ in grouped}

    def apply_update(self, update: MapUpdate) -> None:
        """Apply one delta (places first, then the complete new rows), and set ``seq``.

        A row whose probabilities are all 0 is removed (the action becomes unknown). An edge that
        names a place the mirror does not know yet creates a hypothetical placeholder, which the
        place's own ``PlaceInfo`` (same or later delta) fills in.
        """
        if update.action_count != self.action_count:
            raise ValueError(f"map has {update.action_count} actions, the mirror {self.action_count}")
        for place in update.places:
            self._set_place(place)
        changed = self._set_rows(update.edges)
        self.seq = update.seq
        self.version += 1
        self._log_rows(changed)

    @classmethod
    def from_snapshot(cls, snapshot: MapSnapshot) -> PlaceGraph:
        """A new mirror holding the whole ``snapshot`` (after a missed delta)."""
        graph = cls(snapshot.action_count, step_m=snapshot.step_m,
                    influence_radius_m=snapshot.influence_radius_m, capacity=max(64, len(snapshot.places)))
        for place in snapshot.places:
            graph._set_place(place)
        graph._set_rows(snapshot.edges)
        graph.seq = snapshot.seq
        graph.version += 1
        return graph

    def is_behind(self, map_seq: int) -> bool:
        """Whether the belief's ``map_seq`` is ahead of this mirror."""
        return map_seq > self.seq

    def accepts(self, update: MapUpdate) -> bool:
        """Whether ``update`` is the next delta (an empty mirror accepts only ``seq`` 0)."""
        return update.seq == self.seq + 1

    def sector_point(self, x_m: float, y_m: float, action: int) -> tuple[float, float]:
        """The point ``step_m`` along the centre of sector ``action`` from ``(x_m, y_m)``."""
        return sector_step(x_m, y_m, action, self.action_count - 1, self.step_m)


def first_place(outcomes: tuple[int, ...]) -> int:
    """The first outcome of a row that is a place (``BLOCKED`` if none)."""
    for o in outcomes:
        if o != BLOCKED:
            return o
    return BLOCKED
