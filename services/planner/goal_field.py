"""Distance fields over the confident transitions of the map: to the goal, to the nearest novelty.

Pure and vectorised: the graph of confident transitions is read from ``PlaceGraph.row_to/row_p``
with numpy masks (no Python loop over places) and ``scipy.sparse.csgraph`` runs Dijkstra. Costs are
in *steps*: a transition of probability ``p`` costs ``1 - ln p`` (one step plus its surprise), so
the field prefers short paths and, among them, sure ones. The tree search uses the fields as the
value of its frontier nodes, which lets a goal 30 m away pull as strongly as one within the horizon
(the reference's inductive term looked 10 steps back and was rebuilt in every EFE evaluation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from services.planner.graph import FloatArray, IntArray, PlaceGraph


@dataclass(frozen=True, slots=True)
class ConfidentGraph:
    """The confident transitions of a map as a sparse matrix.

    Attributes:
        matrix: ``(n, n)`` CSR, entry ``[s, o]`` is the cheapest cost of a move s -> o, steps.
        source: Shape ``(m,)``: start index of each kept transition (deduplicated, no self-loops).
        target: Shape ``(m,)``: end index.
        cost: Shape ``(m,)``: cost in steps (>= 1).
    """

    matrix: csr_matrix
    source: IntArray
    target: IntArray
    cost: FloatArray

    @property
    def size(self) -> int:
        """Number of places."""
        shape = self.matrix.shape
        assert shape is not None
        return int(shape[0])


def confident_graph(graph: PlaceGraph, *, min_probability: float, risk_steps: float | None = None) -> ConfidentGraph:
    """Transitions with probability at least ``min_probability``.

    Args:
        graph: The map.
        min_probability: Transitions less likely than this are left out.
        risk_steps: None: a transition of probability ``p`` costs ``1 - ln p`` steps (one step plus
            its surprise). A number ``k``: it costs ``(1 + k (1 - p)) / p`` steps, the expected cost
            of trying until it succeeds when every attempt costs one step plus ``k`` steps' worth
            of collision risk times P(BLOCKED) (``k = w_c / time_cost``): the cost the tree search
            charges for the same move, so the field it reads at its frontier is not more optimistic
            than the moves it simulates (an optimistic field makes the search hover next to a risky
            edge instead of taking it).

    Returns:
        The graph, deduplicated to the cheapest transition per (source, target), sources and
        targets ascending. Each place's out-edges are kept in ``graph.derived`` and recomputed only
        for the places whose rows a ``MapUpdate`` changed (``PlaceGraph.changed_sources``), so a
        decision does not rebuild them from every row of the map.
    """
    key = ("confident", min_probability, risk_steps)
    rows = graph.derived.get(key)
    if not isinstance(rows, _ConfidentRows):
        rows = _ConfidentRows(min_probability, risk_steps)
        graph.derived[key] = rows
    rows.sync(graph)
    return rows.graph(graph.size)


class _ConfidentRows:
    """Each place's confident out-edges, padded: ``target[i, :degree[i]]`` ascending, ``cost`` alike."""

    def __init__(self, min_probability: float, risk_steps: float | None) -> None:
        self.min_probability = min_probability
        self.risk_steps = risk_steps
        self.version = -1
        self.target = np.full((0, 4), -1, dtype=np.int64)
        self.cost = np.zeros((0, 4))
        self.degree = np.zeros(0, dtype=np.int64)

    def sync(self, graph: PlaceGraph) -> None:
        """Bring the rows up to ``graph.version`` (only the changed places; all when too far behind)."""
        n = graph.size
        changed = graph.changed_sources(self.version) if self.version >= 0 else None
        if changed is None:
            self.degree = np.zeros(0, dtype=np.int64)
            changed = np.arange(n, dtype=np.int64)
        if len(self.degree) < n:
            self._grow(n)
        changed = changed[changed < n]
        if changed.size:
            self._recompute(graph, changed)
        self.version = graph.version

    def _grow(self, n: int) -> None:
        cap = max(n, 2 * len(self.degree), 64)
        width = self.target.shape[1]
        target = np.full((cap, width), -1, dtype=np.int64)
        cost = np.zeros((cap, width))
        degree = np.zeros(cap, dtype=np.int64)
        k = len(self.degree)
        target[:k], cost[:k], degree[:k] = self.target[:k], self.cost[:k], self.degree
        self.target, self.cost, self.degree = target, cost, degree

    def _recompute(self, graph: PlaceGraph, sources: IntArray) -> None:
        to = graph.row_to[sources]
        p = graph.row_p[sources]
        mask = (to >= 0) & (p >= self.min_probability)
        local, _action, slot = np.nonzero(mask)
        src_i = sources[local]
        dst = to[local, _action, slot]
        prob = p[local, _action, slot]
        risk = self.risk_steps
        cost = 1.0 - np.log(prob) if risk is None else (1.0 + risk * (1.0 - prob)) / prob
        keep = src_i != dst
        src_i, dst, cost = src_i[keep], dst[keep], cost[keep]
        self.target[sources] = -1
        self.degree[sources] = 0
        if src_i.size == 0:
            return
        order = np.lexsort((cost, dst, src_i))
        src_i, dst, cost = src_i[order], dst[order], cost[order]
        first = np.ones(src_i.size, dtype=bool)
        first[1:] = (src_i[1:] != src_i[:-1]) | (dst[1:] != dst[:-1])
        src_i, dst, cost = src_i[first], dst[first], cost[first]
        starts = np.flatnonzero(np.r_[True, src_i[1:] != src_i[:-1]])
        counts = np.diff(np.r_[starts, src_i.size])
        rank = np.arange(src_i.size) - np.repeat(starts, counts)
        width = int(rank.max()) + 1
        if width > self.target.shape[1]:
            grow = width - self.target.shape[1]
            self.target = np.pad(self.target, ((0, 0), (0, grow)), constant_values=-1)
            self.cost = np.pad(self.cost, ((0, 0), (0, grow)))
        self.target[src_i, rank] = dst
        self.cost[src_i, rank] = cost
        self.degree[src_i[starts]] = counts

    def graph(self, n: int) -> ConfidentGraph:
        """The ``ConfidentGraph`` of the first ``n`` places."""
        present = self.target[:n] >= 0
        target = self.target[:n][present]
        cost = self.cost[:n][present]
        degree = self.degree[:n]
        source = np.repeat(np.arange(n, dtype=np.int64), degree)
        indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(degree, out=indptr[1:])
        matrix = csr_matrix((cost, target.astype(np.int32), indptr), shape=(n, n))
        return ConfidentGraph(matrix, source, target, cost)


def distance_to(cg: ConfidentGraph, sources: IntArray) -> FloatArray:
    """Cost in steps from every place to the nearest of ``sources`` (inf where none is reachable).

    Returns:
        Shape ``(cg.size,)``; 0 at the sources.
    """
    if cg.size == 0:
        return np.zeros(0)
    if sources.size == 0:
        return np.full(cg.size, np.inf)
    dist = dijkstra(cg.matrix.T.tocsr(), directed=True, indices=sources, min_only=True)
    return np.asarray(dist, dtype=np.float64)


def best_gain_field(cg: ConfidentGraph, gain: FloatArray, *, cost_per_step: float,
                    min_gain: float = 0.0) -> FloatArray:
    """Best gain minus travel cost from every place: ``V(s) = max_o (gain[o] - cost_per_step * d(s, o))``.

    One Dijkstra on the reversed graph from a virtual source joined to every place ``o`` with
    ``gain[o] > 0`` at cost ``(max gain - gain[o]) / cost_per_step`` (non-negative), so
    ``V = max gain - cost_per_step * D``.

    Args:
        cg: Confident transitions.
        gain: Shape ``(cg.size,)``, nats (places with gain <= ``min_gain`` are not targets).
        cost_per_step: Nats per step of travel (> 0).
        min_gain: Places with this gain or less are not targets, nats (the stop bound: a place
            that would not keep the exploration going must not pull it either).

    Returns:
        Shape ``(cg.size,)``, nats; ``-inf`` where no target is reachable.
    """
    n = cg.size
    targets = np.flatnonzero(gain > min_gain)
    if n == 0 or targets.size == 0 or cost_per_step <= 0:
        return np.full(n, -np.inf)
    top = float(gain[targets].max())
    reversed_ = cg.matrix.T.tocoo()
    rows = np.concatenate([reversed_.row, np.full(targets.size, n)])
    cols = np.concatenate([reversed_.col, targets])
    vals = np.concatenate([reversed_.data, (top - gain[targets]) / cost_per_step + 1e-9])
    aug = csr_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))
    dist = np.asarray(dijkstra(aug, directed=True, indices=n), dtype=np.float64)[:n]
    return np.where(np.isfinite(dist), top - cost_per_step * dist, -np.inf)


def distance_beyond(cg: ConfidentGraph, dist: FloatArray) -> FloatArray:
    """Cost from every place to a source *other than itself*: ``min_o (c(s, o) + dist[o])``.

    Returns:
        Shape ``(cg.size,)``; inf for a place without confident outgoing transitions.
    """
    out = np.full(cg.size, np.inf)
    if cg.source.size:
        np.minimum.at(out, cg.source, cg.cost + dist[cg.target])
    return out


def reachable_from(cg: ConfidentGraph, start: int) -> IntArray:
    """Indices of the places reachable from ``start`` over confident transitions (``start`` too)."""
    if cg.size == 0:
        return np.zeros(0, dtype=np.int64)
    order = breadth_first_order(cg.matrix, start, directed=True, return_predecessors=False)
    return np.asarray(order, dtype=np.int64)


def shortest_path(cg: ConfidentGraph, start: int, goals: IntArray) -> list[int]:
    """Indices of a cheapest path from ``start`` to the nearest of ``goals`` (empty if none)."""
    if cg.size == 0 or goals.size == 0:
        return []
    dist, pred = dijkstra(cg.matrix, directed=True, indices=start, return_predecessors=True)
    reachable = goals[np.isfinite(dist[goals])]
    if reachable.size == 0:
        return []
    node = int(reachable[np.argmin(dist[reachable])])
    path = [node]
    while node != start:
        node = int(pred[node])
        if node < 0:
            return []
        path.append(node)
    return path[::-1]


def metric_graph(cg: ConfidentGraph, x_m: FloatArray, y_m: FloatArray, *, step_m: float) -> ConfidentGraph:
    """The same transitions, each cost times its length in steps: ``(1 - ln p) * max(hop_m / step_m, 0.1)``.

    A path over it is short in metres (a diagonal hop costs its length, not one step) and, among
    equally short ones, sure; ``shortest_path`` on it is the route to drive.

    Args:
        cg: Confident transitions (costs in steps).
        x_m: Place x by index, metres, shape ``(>= cg.size,)``.
        y_m: Place y by index, metres.
        step_m: Nominal length of one step, metres (> 0).
    """
    n = cg.size
    hop = np.hypot(x_m[:n][cg.target] - x_m[:n][cg.source], y_m[:n][cg.target] - y_m[:n][cg.source])
    cost = cg.cost * np.maximum(hop / step_m, 0.1)
    matrix = csr_matrix((cost, (cg.source, cg.target)), shape=(n, n))
    return ConfidentGraph(matrix, cg.source, cg.target, cost)
