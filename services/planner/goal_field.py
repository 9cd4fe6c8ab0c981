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
        The graph, deduplicated to the cheapest transition per (source, target).
    """
    n = graph.size
    to = graph.row_to[:n]
    p = graph.row_p[:n]
    mask = (to >= 0) & (p >= min_probability)
    src_i, _action, slot = np.nonzero(mask)
    dst = to[src_i, _action, slot]
    prob = p[src_i, _action, slot]
    cost = 1.0 - np.log(prob) if risk_steps is None else (1.0 + risk_steps * (1.0 - prob)) / prob
    keep = src_i != dst
    src_i, dst, cost = src_i[keep], dst[keep], cost[keep]
    if src_i.size:
        order = np.lexsort((cost, dst, src_i))
        src_i, dst, cost = src_i[order], dst[order], cost[order]
        first = np.ones(src_i.size, dtype=bool)
        first[1:] = (src_i[1:] != src_i[:-1]) | (dst[1:] != dst[:-1])
        src_i, dst, cost = src_i[first], dst[first], cost[first]
    matrix = csr_matrix((cost, (src_i, dst)), shape=(n, n))
    return ConfidentGraph(matrix, src_i.astype(np.int64), dst.astype(np.int64), cost)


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
