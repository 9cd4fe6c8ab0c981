"""The cognitive map as data: places, view counts, sparse transition rows, a grid hash, sector geometry.

Pure: no I/O, no logging, no clock. ``PlaceMap`` is immutable; ``MapEditor`` copies what a step
changes (copy-on-write per place, O(1) per update plus one O(N) pointer copy per step) and returns a
new ``PlaceMap``. Nothing here does inference; ``core`` does.

A transition row is the Dirichlet count vector of one (place, action): a sorted tuple of
``(target_place_id, count)`` pairs where target ``BLOCKED`` (-1) means "the action leaves the robot
where it is". Counts are never negative.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from operator import itemgetter

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

BLOCKED = -1
"""Target id of the BLOCKED outcome of a transition row."""

Row = tuple[tuple[int, float], ...]
"""Transition row: sorted ``(target_place_id, count)`` pairs, target ``BLOCKED`` for blocked."""

Cell = tuple[int, int]

_EMPTY_ROWS: Mapping[int, Row] = {}
_EMPTY_VIEWS: Mapping[int, float] = {}


def readonly(arr: np.ndarray) -> np.ndarray:
    """``arr`` made read-only (state arrays are never mutated), returned for chaining."""
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, slots=True)
class PlaceMap:
    """Every place and transition of the map. Never mutated; ``MapEditor`` makes the next one.

    Attributes:
        xy: Place poses in the believed frame, shape (N, 2), metres, read-only.
        visited: Whether the robot has been at the place, shape (N,), read-only.
        view_counts: Per place, Dirichlet counts over view ids (A_o), ``{view_id: count}``.
        rows: Per place, ``{action: Row}`` for the actions with any evidence.
        cells: Grid hash, cell index -> ids of the places in that cell.
        view_index: View id -> ids of the places whose counts include it.
        cell_m: Side of a grid cell, metres.
    """

    xy: FloatArray
    visited: BoolArray
    view_counts: tuple[Mapping[int, float], ...]
    rows: tuple[Mapping[int, Row], ...]
    cells: Mapping[Cell, tuple[int, ...]]
    view_index: Mapping[int, tuple[int, ...]]
    cell_m: float

    @staticmethod
    def empty(cell_m: float) -> PlaceMap:
        """A map without places, hashed on cells of ``cell_m`` metres."""
        return PlaceMap(xy=readonly(np.zeros((0, 2))), visited=readonly(np.zeros(0, dtype=bool)),
                        view_counts=(), rows=(), cells={}, view_index={}, cell_m=cell_m)

    @property
    def place_count(self) -> int:
        """Number of places N."""
        return len(self.rows)

    def row(self, place_id: int, action: int) -> Row:
        """The transition row of (place_id, action); empty when nothing was learned."""
        return self.rows[place_id].get(action, ())

    def near(self, x_m: float, y_m: float, radius_m: float) -> list[int]:
        """Ids of the places within ``radius_m`` of (x_m, y_m), nearest first."""
        ids = self._cell_candidates(x_m, y_m, radius_m)
        if not ids:
            return []
        arr = np.fromiter(ids, dtype=np.int64, count=len(ids))
        d2 = np.sum((self.xy[arr] - (x_m, y_m)) ** 2, axis=1)
        keep = d2 <= radius_m * radius_m
        order = np.argsort(d2[keep], kind="stable")
        return [int(i) for i in arr[keep][order]]

    def nearest(self, x_m: float, y_m: float, radius_m: float, *, exclude: int = -2) -> int:
        """Id of the nearest place within ``radius_m`` other than ``exclude``, or -1."""
        for place_id in self.near(x_m, y_m, radius_m):
            if place_id != exclude:
                return place_id
        return -1

    def _cell_candidates(self, x_m: float, y_m: float, radius_m: float) -> list[int]:
        c = self.cell_m
        i0, i1 = math.floor((x_m - radius_m) / c), math.floor((x_m + radius_m) / c)
        j0, j1 = math.floor((y_m - radius_m) / c), math.floor((y_m + radius_m) / c)
        out: list[int] = []
        cells = self.cells
        if (i1 - i0 + 1) * (j1 - j0 + 1) > len(cells):  # a huge radius: visit the occupied cells instead
            for (i, j), found in cells.items():
                if i0 <= i <= i1 and j0 <= j <= j1:
                    out.extend(found)
            return out
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                found = cells.get((i, j))
                if found:
                    out.extend(found)
        return out

    def best_view(self, place_id: int) -> tuple[int, float]:
        """The place's most counted view id and its share of the counts, or (-1, 0.0)."""
        counts = self.view_counts[place_id]
        if not counts:
            return -1, 0.0
        view_id = max(counts, key=lambda v: (counts[v], -v))
        return view_id, counts[view_id] / sum(counts.values())


def cell_of(x_m: float, y_m: float, cell_m: float) -> Cell:
    """Grid-hash cell of a point."""
    return math.floor(x_m / cell_m), math.floor(y_m / cell_m)


def row_total(row: Row) -> float:
    """Sum of a row's counts (in the row's order)."""
    return sum([c for _, c in row])


def row_probabilities(row: Row) -> list[tuple[int, float, float]]:
    """``(target, probability, count)`` of a row, probabilities = counts / total (empty if total is 0)."""
    total = row_total(row)
    if total <= 0:
        return []
    return [(t, c / total, c) for t, c in row]


def add_to_row(row: Row, target: int, delta: float, *, max_targets: int, count_cap: float) -> Row:
    """Add ``delta`` to ``target``'s count; floor at zero, keep ``max_targets`` places, cap the total.

    Args:
        row: The current row.
        target: Place id, or ``BLOCKED``.
        delta: Signed pseudo-count.
        max_targets: Place outcomes kept (the weakest other one is dropped when exceeded).
        count_cap: When the total exceeds it, every count is scaled so that the total equals it.

    Returns:
        The new row; entries whose count reached zero are removed.
    """
    counts = dict(row)
    counts[target] = max(0.0, counts.get(target, 0.0) + delta)
    if min(counts.values()) <= 0.0:  # (the filter only when there is something to drop: the same dict)
        counts = {t: c for t, c in counts.items() if c > 0.0}
    if len(counts) - (BLOCKED in counts) > max_targets:
        places = [t for t in counts if t != BLOCKED]
        while len(places) > max_targets:
            weakest = min((t for t in places if t != target), key=lambda t: (counts[t], t))
            del counts[weakest]
            places.remove(weakest)
    total = sum(counts.values())
    if total > count_cap:
        scale = count_cap / total
        counts = {t: c * scale for t, c in counts.items()}
    return tuple(sorted(counts.items()))


class MapEditor:
    """Mutable working copy of a ``PlaceMap`` for one step; ``freeze()`` returns the new map.

    Only what is touched is copied. The changed place and row sets are kept for the map delta.
    """

    def __init__(self, base: PlaceMap) -> None:
        self._base = base
        self.cell_m = base.cell_m
        n = base.place_count
        self._xy = np.zeros((max(16, 2 * n), 2))
        self._xy[:n] = base.xy
        self._visited = list(base.visited.tolist())
        self._views = list(base.view_counts)
        self._rows = list(base.rows)
        self._cells: Mapping[Cell, tuple[int, ...]] = base.cells
        self._cells_copied = False
        self._view_index: Mapping[int, tuple[int, ...]] = base.view_index
        self._index_copied = False
        self._n = n
        self._rows_copied: set[int] = set()
        self.changed_places: set[int] = set()
        self.changed_rows: set[tuple[int, int]] = set()

    @property
    def place_count(self) -> int:
        """Number of places so far."""
        return self._n

    @property
    def xy(self) -> FloatArray:
        """Place poses so far, shape (N, 2) (a view; do not keep)."""
        return self._xy[: self._n]

    def add_place(self, x_m: float, y_m: float, *, visited: bool) -> int:
        """Append a place and return its id."""
        if self._n == len(self._xy):
            grown = np.zeros((2 * len(self._xy), 2))
            grown[: self._n] = self._xy[: self._n]
            self._xy = grown
        place_id = self._n
        self._xy[place_id] = (x_m, y_m)
        self._n += 1
        self._visited.append(visited)
        self._views.append(_EMPTY_VIEWS)
        self._rows.append(_EMPTY_ROWS)
        if not self._cells_copied:
            self._cells = dict(self._cells)
            self._cells_copied = True
        cell = cell_of(x_m, y_m, self.cell_m)
        cells = self._cells
        assert isinstance(cells, dict)
        cells[cell] = cells.get(cell, ()) + (place_id,)
        self.changed_places.add(place_id)
        return place_id

    def visited(self, place_id: int) -> bool:
        """Whether the robot has been at the place."""
        return bool(self._visited[place_id])

    def visited_ids(self) -> IntArray:
        """Ids of the visited places so far, ascending."""
        return np.flatnonzero(np.array(self._visited, dtype=bool))

    def set_visited(self, place_id: int) -> None:
        """Mark a place visited."""
        if not self._visited[place_id]:
            self._visited[place_id] = True
            self.changed_places.add(place_id)

    def add_view(self, place_id: int, view_id: int, amount: float) -> None:
        """Add ``amount`` to the place's count of ``view_id``."""
        counts = dict(self._views[place_id])
        if view_id not in counts:
            if not self._index_copied:
                self._view_index = dict(self._view_index)
                self._index_copied = True
            index = self._view_index
            assert isinstance(index, dict)
            index[view_id] = index.get(view_id, ()) + (place_id,)
        counts[view_id] = counts.get(view_id, 0.0) + amount
        self._views[place_id] = counts
        self.changed_places.add(place_id)

    def row(self, place_id: int, action: int) -> Row:
        """The current row of (place_id, action)."""
        return self._rows[place_id].get(action, ())

    def update_row(self, place_id: int, action: int, target: int, delta: float, *,
                   max_targets: int, count_cap: float) -> None:
        """Apply ``add_to_row`` to (place_id, action)."""
        if place_id not in self._rows_copied:
            self._rows[place_id] = dict(self._rows[place_id])
            self._rows_copied.add(place_id)
        rows = self._rows[place_id]
        assert isinstance(rows, dict)
        new = add_to_row(rows.get(action, ()), target, delta, max_targets=max_targets, count_cap=count_cap)
        if new:
            rows[action] = new
        else:
            rows.pop(action, None)
        self.changed_rows.add((place_id, action))

    def view_terms(self, place_ids: IntArray, view_id: int) -> tuple[FloatArray, FloatArray]:
        """Counts of ``view_id`` and total view counts of the given places, both shape (len(place_ids),)."""
        hits = np.empty(len(place_ids))
        totals = np.empty(len(place_ids))
        views = self._views
        for k, place_id in enumerate(place_ids):
            counts = views[place_id]
            hits[k] = counts.get(view_id, 0.0)
            totals[k] = sum(counts.values()) if counts else 0.0
        return hits, totals

    def places_with_view(self, view_id: int, limit: int) -> list[int]:
        """Up to ``limit`` places that have shown ``view_id``, most counts first."""
        found = self._view_index.get(view_id, ())
        if len(found) <= limit:
            return list(found)
        views = self._views
        return sorted(found, key=lambda p: (-views[p][view_id], p))[:limit]

    def freeze(self) -> PlaceMap:
        """The new immutable map."""
        n = self._n
        if n == self._base.place_count and not self.changed_places and not self.changed_rows:
            return self._base
        return PlaceMap(
            xy=readonly(self._xy[:n].copy()),
            visited=readonly(np.array(self._visited, dtype=bool)),
            view_counts=tuple(self._views),
            rows=tuple(self._rows),
            cells=self._cells,
            view_index=self._view_index,
            cell_m=self.cell_m,
        )

    def near(self, x_m: float, y_m: float, radius_m: float) -> list[int]:
        """Ids of the places within ``radius_m`` (including the ones added in this step), nearest first.

        Ties keep the id order of the cells visited (a stable sort), the order numpy's gave.
        """
        c = self.cell_m
        ids: list[int] = []
        i0, i1 = math.floor((x_m - radius_m) / c), math.floor((x_m + radius_m) / c)
        j0, j1 = math.floor((y_m - radius_m) / c), math.floor((y_m + radius_m) / c)
        if (i1 - i0 + 1) * (j1 - j0 + 1) > len(self._cells):  # a huge radius: visit the occupied cells instead
            for (i, j), found in self._cells.items():
                if i0 <= i <= i1 and j0 <= j <= j1:
                    ids.extend(found)
        else:
            get = self._cells.get
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    found = get((i, j))
                    if found:
                        ids.extend(found)
        if not ids:
            return []
        item = self._xy.item  # a Python float without a numpy scalar in between (the same value)
        r2 = radius_m * radius_m
        close: list[tuple[float, int]] = []
        for place_id in ids:
            dx, dy = item(place_id, 0) - x_m, item(place_id, 1) - y_m
            d2 = dx * dx + dy * dy
            if d2 <= r2:
                close.append((d2, place_id))
        close.sort(key=itemgetter(0))
        return [place_id for _, place_id in close]
