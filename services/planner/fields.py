"""Value fields over the whole map: the goal score and the value beyond the search frontier (one Dijkstra each).

Pure: no I/O. ``compute_fields`` turns the goal and the expected novelty into per-place values the
tree search and the path policies read (``Fields``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.planner import efe, goal_field, picture
from services.planner.config import PlannerConfig
from services.planner.graph import FloatArray, PlaceGraph
from services.planner.plan import Goal


@dataclass(frozen=True, slots=True)
class Fields:
    """Per-decision arrays over places, shape ``(graph.size,)``.

    Attributes:
        info_gain: Visual novelty, nats.
        goal_score: Goal score in [0, 1] (zeros without a goal).
        leaf_value: Value of the search frontier, nats.
        goal_distance: Steps to the goal (inf without a goal or path).
        novelty_distance: Steps to the nearest place with novelty above the stop bound.
        floor_value: Lower bound of the frontier value in the non-additive mode (None otherwise), nats.
    """

    info_gain: FloatArray
    goal_score: FloatArray
    leaf_value: FloatArray
    goal_distance: FloatArray
    novelty_distance: FloatArray
    floor_value: FloatArray | None = None


def goal_scores(graph: PlaceGraph, goal: Goal, config: PlannerConfig) -> FloatArray:
    """Goal score of every place (zeros when the goal is not specified). Shape ``(graph.size,)``."""
    if goal.kind != "reach":
        return np.zeros(graph.size)
    if goal.picture is not None:
        return picture.goal_scores(graph, goal.picture, config.picture)
    if goal.view_id >= 0:
        return efe.view_goal_score(graph, goal.view_id)
    if goal.believed_xy_m is not None:
        x, y = goal.believed_xy_m
        return efe.pose_goal_score(graph, x, y, sigma_m=config.efe.goal_pose_sigma_m)
    return np.zeros(graph.size)


def time_value(distance: FloatArray, cost: float, gamma: float, max_depth: int) -> FloatArray:
    """Discounted sum of ``-cost`` per step over ``distance - 1`` steps (``-cost/(1-gamma)`` if inf)."""
    worst = -cost / (1.0 - gamma) if gamma < 1 else -cost * max_depth * 4
    steps = np.maximum(distance - 1.0, 0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        v = -cost * (1.0 - np.power(gamma, steps)) / (1.0 - gamma) if gamma < 1 else -cost * steps
    return np.where(np.isfinite(distance), np.maximum(v, worst), worst)


def compute_fields(graph: PlaceGraph, cg: goal_field.ConfidentGraph, score: FloatArray, *, w_e: float,
                   w_p: float, time_cost: float, config: PlannerConfig, nonadditive: bool = False,
                   commit: int = -1) -> Fields:
    """The search-frontier value from the goal and novelty fields (vectorised, one Dijkstra each).

    The value of a frontier place ``s`` is what the in-tree terms would add up to along the
    cheapest confident path: ``-w_p`` per step until the goal (distance ``L_goal``), or, exploring,
    ``-time_cost`` per step until the nearest novelty other than ``s`` (distance ``L_new``) and then
    its novelty, all discounted: ``w_e ig* gamma^(L_new-1) - time_cost sum_{t < L_new-1} gamma^t``.

    Args:
        graph: The map.
        cg: Its confident transitions.
        score: Goal score by place, shape ``(graph.size,)``.
        w_e: Exploration weight (0: no novelty field).
        w_p: Preference weight (0: no goal field).
        time_cost: Cost of a step while exploring, nats.
        config: Planner configuration.
        nonadditive: Lidar novelty (``efe.novelty_known``): the frontier value of ``s`` is the best
            gain minus travel cost ``max_o (w_e ig_o - time_cost d(s, o))`` (``best_gain_field``),
            the search subtracting what its path already gained; the floor is the cost of reaching
            the nearest novelty. Exploring only (``w_p`` 0).
        commit: Place index credited ``novelty_commit_nats / w_e`` more gain while its own exceeds
            ``min_novelty_gain_nats`` (non-additive mode only; -1 for none).

    Returns:
        The fields.
    """
    n = graph.size
    gamma = config.mcts.discount
    depth = config.mcts.max_depth
    ig = efe.place_info_gain(graph, config.efe)
    if nonadditive and 0 <= commit < n and ig[commit] >= config.efe.min_novelty_gain_nats and w_e > 0:
        ig = ig.copy()
        ig[commit] += config.efe.novelty_commit_nats / w_e
    leaf = np.zeros(n)
    novelty_distance = np.full(n, np.inf)
    goal_distance = np.full(n, np.inf)
    if nonadditive and w_e > 0 and time_cost > 0 and w_p == 0:
        sources = np.flatnonzero(ig >= config.efe.min_novelty_gain_nats)
        novelty_distance = goal_field.distance_to(cg, sources)
        beyond = goal_field.distance_beyond(cg, novelty_distance)
        floor = time_value(beyond, time_cost, gamma, depth)
        best = goal_field.best_gain_field(cg, w_e * ig, cost_per_step=time_cost,
                                          min_gain=w_e * config.efe.min_novelty_gain_nats * (1 - 1e-9))
        leaf = np.where(np.isfinite(best), best, floor)
        return Fields(ig, score, leaf, goal_distance, novelty_distance, floor)
    if w_e > 0:
        sources = np.flatnonzero(ig >= config.efe.min_info_gain_nats)
        novelty_distance = goal_field.distance_to(cg, sources)
        beyond = goal_field.distance_beyond(cg, novelty_distance)
        with np.errstate(over="ignore", invalid="ignore"):
            pull = w_e * config.efe.view_novelty_nats * np.power(gamma, np.maximum(beyond - 1.0, 0.0))
        leaf += np.where(np.isfinite(beyond), pull, 0.0)
        if time_cost > 0:
            leaf += time_value(beyond, time_cost, gamma, depth)
    if w_p > 0:
        goal_distance = goal_field.distance_to(cg, np.flatnonzero(score >= config.efe.goal_reached_score))
        leaf += time_value(goal_distance, w_p, gamma, depth)
    return Fields(ig, score, leaf, goal_distance, novelty_distance)
