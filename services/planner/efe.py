"""Expected free energy of moves on the cognitive map (de Tinguy et al., ICCAS 2025, Sec. III-C).

Pure functions: no I/O, no logging. Sign convention: we compute ``neg_efe`` (-G, higher is better),
as pymdp does, and call it the *value* of a move:

    neg_efe(s, a) = w_e * IG(s, a) + w_p * U(s, a) - w_c * P(BLOCKED | s, a)

Glossary (math notation is used in this module only):

- ``s``: the place a move starts from; ``a``: an action (yaw sector, or STAY, the last).
- ``B[o | s, a]``: the belief's transition row; ``o`` a place or BLOCKED (the robot stays at ``s``).
- ``IG``: epistemic value in nats, the information gained about *what the robot will see*
  (``ig_o``: visual novelty of place ``o``, full for a never-visited or hypothetical place, a
  fraction ``revisit_fraction * (1 - view_confidence)`` for a visited one) and about *where it will
  be* (``H[B[. | s, a]]``, weighted by ``transition_info_weight``):
  ``IG = sum_o B[o|s,a] ig_o + w_H H[B[.|s,a]]``. Places already visited on the imagined path give
  no novelty a second time. Actions without a row are not "uniform columns" with ``ln S`` of
  entropy (the reference's artefact): they get ``unknown_info_gain_nats``, 0 by default.
- ``lnC[o]``: log preference, ``ln(C_min + (1 - C_min) * score_o)`` with ``C_min = e^-1``, so the
  goal scores 0 and any other place -1 nats; ``score_o`` is the view-goal match (dominant view id
  equals the goal view, times its confidence) or a Gaussian of the distance to a goal pose.
  ``U(s, a) = sum_o B[o|s,a] lnC[o]`` (BLOCKED is valued at ``lnC[s]``).
- ``w_e, w_p, w_c``: exploration, preference and collision weights (configuration).
- ``q``: the belief's posterior over its top places (re-localisation).
- ``MI``: mutual information between the true place among ``q`` and the next observation
  ``y`` (the dominant view of the outcome, "new view", "blocked" or "unknown"):
  ``MI(a) = H[sum_h q_h P(y|h,a)] - sum_h q_h H[P(y|h,a)]``, the expected reduction of the
  entropy of ``q`` after one move.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from services.planner.config import EfeConfig, PlannerConfig
from services.planner.graph import BLOCKED, FloatArray, PlaceGraph, Row

C_MIN = math.exp(-1.0)
"""Preference of a non-goal place (lnC = -1)."""
UNKNOWN = -3
"""Outcome code of a move without a row: where it leads is unknown (a terminal of the search)."""


@dataclass(frozen=True, slots=True)
class Terms:
    """The three terms of one move, before weighting.

    Attributes:
        info_gain: IG, nats (>= 0).
        utility: U, nats (<= 0).
        collision: P(BLOCKED), in [0, 1].
    """

    info_gain: float
    utility: float
    collision: float

    def value(self, *, w_e: float, w_p: float, w_c: float) -> float:
        """neg_efe = w_e IG + w_p U - w_c P(BLOCKED)."""
        return w_e * self.info_gain + w_p * self.utility - w_c * self.collision


def place_info_gain(graph: PlaceGraph, config: EfeConfig) -> FloatArray:
    """Expected information gain ``ig_o`` of every place, nats: what the robot expects to learn there.

    Where the belief estimated the place's expected novelty (``novelty_m2``, the unknown area its
    lidar would see), the lidar is the dominant new observation and
    ``ig_o = novelty_nats_per_m2 * novelty_m2 + view term``, the view term being
    ``novelty_view_nats`` for an unvisited place (a new view, small: the surroundings are what is
    new) and 0 for a visited one. Where it did not (no lidar sweep), only views are novel:
    ``view_novelty_nats`` for an unvisited (or hypothetical) place,
    ``view_novelty_nats * revisit_fraction * (1 - view_confidence)`` for a visited one.

    Returns:
        Shape ``(graph.size,)``, nats, non-negative.
    """
    n = graph.size
    visited = graph.visited[:n]
    revisit = config.revisit_fraction * (1.0 - np.clip(graph.view_confidence[:n], 0.0, 1.0))
    views_only = config.view_novelty_nats * np.where(visited, revisit, 1.0)
    novelty = graph.novelty_m2[:n]
    known = np.isfinite(novelty)
    lidar = config.novelty_nats_per_m2 * np.where(known, novelty, 0.0) + np.where(visited, 0.0,
                                                                                  config.novelty_view_nats)
    return np.where(known, lidar, views_only)


def novelty_known(graph: PlaceGraph) -> bool:
    """Whether the belief estimates expected novelty (any place carries ``novelty_m2``)."""
    return bool(np.any(np.isfinite(graph.novelty_m2[: graph.size])))


def view_goal_score(graph: PlaceGraph, goal_view_id: int) -> FloatArray:
    """Goal score of every place for a goal view: its view confidence if its dominant view matches.

    Returns:
        Shape ``(graph.size,)``, in [0, 1]; 0 for hypothetical places (``view_id`` -1).
    """
    n = graph.size
    match = (graph.view_id[:n] == goal_view_id) & (goal_view_id >= 0)
    conf = np.clip(graph.view_confidence[:n], 0.0, 1.0)
    return np.where(match, np.maximum(conf, 1e-3), 0.0)


def pose_goal_score(graph: PlaceGraph, x_m: float, y_m: float, *, sigma_m: float) -> FloatArray:
    """Goal score of every place for a goal pose: ``exp(-d^2 / (2 sigma^2))``, d in metres.

    Returns:
        Shape ``(graph.size,)``, in (0, 1].
    """
    n = graph.size
    d2 = (graph.x_m[:n] - x_m) ** 2 + (graph.y_m[:n] - y_m) ** 2
    return np.exp(-d2 / (2.0 * sigma_m**2))


def log_preference(score: FloatArray) -> FloatArray:
    """LnC from goal scores: ``ln(C_MIN + (1 - C_MIN) score)``, in [-1, 0] nats. Shape kept."""
    return np.log(C_MIN + (1.0 - C_MIN) * np.clip(score, 0.0, 1.0))


def row_terms(row: Row, s: int, ig: Sequence[float] | FloatArray, ln_c: Sequence[float] | FloatArray,
              seen: set[int] | frozenset[int],
              *, transition_info_weight: float, gained: float | None = None) -> Terms:
    """IG, U and P(BLOCKED) of a move with row ``row`` from place ``s``.

    Args:
        row: B[. | s, a].
        s: Index of the start place (the outcome of BLOCKED).
        ig: ``ig_o`` by place index.
        ln_c: lnC by place index.
        seen: Places already visited on the imagined path (no novelty a second time).
        transition_info_weight: w_H.
        gained: None: novelty adds up along a path (views: every place shows its own). A number:
            the largest ``ig`` already collected on the imagined path; an outcome then adds only
            ``max(0, ig_o - gained)`` (lidar novelty: neighbouring places see the same unknown
            area, so it is not gained twice and a path is worth its most revealing place).

    Returns:
        The unweighted terms.
    """
    info = transition_info_weight * row.entropy_nats
    util = 0.0
    for o, p in zip(row.outcomes, row.probabilities, strict=True):
        if o == BLOCKED:
            util += p * ln_c[s]
        else:
            util += p * ln_c[o]
            if o not in seen:
                info += p * (ig[o] if gained is None else max(0.0, ig[o] - gained))
    return Terms(info, util, row.block_probability)


def unknown_terms(config: EfeConfig, *, ln_c_unknown: float) -> Terms:
    """Terms of a move without a row (nothing learned about it)."""
    p_block = config.unknown_block_probability
    return Terms(config.unknown_info_gain_nats, (1.0 - p_block) * ln_c_unknown, p_block)


def softmax(values: Sequence[float], precision: float) -> list[float]:
    """``softmax(precision * values)``; precision in 1/nats. Same length as ``values``."""
    if not values:
        return []
    v = np.asarray(values, dtype=np.float64) * precision
    v -= v.max()
    e = np.exp(v)
    return (e / e.sum()).tolist()


def _entropy(dist: dict[int, float]) -> float:
    return -sum(p * math.log(p) for p in dist.values() if p > 0)


def relocalisation_gain(graph: PlaceGraph, q: Sequence[tuple[int, float]], action: int,
                        config: EfeConfig) -> tuple[float, float]:
    """MI between the true place and the next view, and the expected P(BLOCKED), for one action.

    Args:
        graph: The map.
        q: ``(place index, probability)`` of the top hypotheses (renormalised here).
        action: The action.
        config: EFE configuration (P(BLOCKED) of unknown rows).

    Returns:
        ``(MI in nats, P(BLOCKED))``; MI is the expected reduction of the entropy of ``q``.
    """
    total = sum(p for _, p in q)
    if total <= 0:
        return 0.0, 0.0
    new_view = -10
    blocked = -11
    unknown = -12
    marginal: dict[int, float] = {}
    conditional_entropy = 0.0
    p_block = 0.0
    for h, qh in q:
        w = qh / total
        row = graph.row(h, action) if action != graph.stay_action else None
        y: dict[int, float] = {}
        if action == graph.stay_action:
            y[int(graph.view_id[h]) if graph.visited[h] else new_view] = 1.0
        elif row is None:
            y[blocked] = config.unknown_block_probability
            y[unknown] = 1.0 - config.unknown_block_probability
            p_block += w * config.unknown_block_probability
        else:
            for o, p in zip(row.outcomes, row.probabilities, strict=True):
                if o == BLOCKED:
                    key = blocked
                elif graph.visited[o] and graph.view_id[o] >= 0:
                    key = int(graph.view_id[o])
                else:
                    key = new_view
                y[key] = y.get(key, 0.0) + p
            p_block += w * row.block_probability
        conditional_entropy += w * _entropy(y)
        for key, p in y.items():
            marginal[key] = marginal.get(key, 0.0) + w * p
    return max(0.0, _entropy(marginal) - conditional_entropy), p_block


def choose_action(values: list[float], config: PlannerConfig, rng: np.random.Generator) -> tuple[int, list[float]]:
    """The index of the chosen move and the softmax probabilities (precision ``mcts.precision``).

    Sampled from the softmax when ``mcts.sample_action``, else the best value.
    """
    probs = softmax(values, config.mcts.precision)
    if config.mcts.sample_action:
        cum = np.cumsum(probs)
        k = int(np.searchsorted(cum, rng.random() * cum[-1], side="right"))
        return min(k, len(values) - 1), probs
    return int(np.argmax(values)), probs
