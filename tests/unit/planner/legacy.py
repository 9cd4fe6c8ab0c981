"""The planner's confident graph as it was before issue 14 (rebuilt from every row each decision): the reference."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

from services.planner.goal_field import ConfidentGraph
from services.planner.graph import PlaceGraph


def confident_graph(graph: PlaceGraph, *, min_probability: float, risk_steps: float | None = None) -> ConfidentGraph:
    """``goal_field.confident_graph`` at commit 0e3f4e2."""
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
