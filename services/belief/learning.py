"""Transition learning (Eq. 2 of de Tinguy et al., ICCAS 2025): what one move teaches the map.

Pure: edits a ``MapEditor`` in place, no I/O. Notation as in ``inference``; ``lambda`` are the signed
learning rates (``LearningRates``).

Learning (Eq. 2): for an experienced transition from s (prob qs_prev(s)) to s' (prob qs(s')),
    n[s, a][s'] += lambda * qs(s') * qs_prev(s)            (default, ``apply_b_factor = False``)
    n[s, a][s'] += lambda * qs(s') * qs_prev(s) * B(s'|s,a)  (the paper's Eq. 2 literally)
The B factor is off by default: a multiplicative update has a fixed point at B = 0, so a transition
the model never predicted (every edge to a new place) can never be learned, and a failure would be
forgotten faster the more it is believed. Negative rates floor the count at 0 and add |lambda| to
BLOCKED. Only the rows of the places involved change: O(1) per update.
"""

from __future__ import annotations

from schemas.geometry import reverse_action
from schemas.motion import MoveStatus
from services.belief.config import BeliefConfig
from services.belief.graph import BLOCKED, FloatArray, IntArray, MapEditor, row_total


def transition_probability(row: tuple[tuple[int, float], ...], target: int, config: BeliefConfig) -> float:
    """Expected B(target | row) with the row's Dirichlet prior (used by the Eq. 2 B factor)."""
    share = config.transition_prior / (config.max_targets + 1)
    count = dict(row).get(target, 0.0)
    return (count + share) / (row_total(row) + config.transition_prior)


def learn_transitions(editor: MapEditor, prev_ids: IntArray, prev_probs: FloatArray, ids: IntArray,
                      probs: FloatArray, *, action: int, status: MoveStatus, target_place_id: int,
                      config: BeliefConfig) -> None:
    """Experienced transition learning (Eq. 2) for one move, in place on ``editor``.

    A move from s to s' != s adds ``experienced_forward`` to n[s, a][s'] and ``experienced_reverse``
    to n[s', reverse(a)][s], weighted by qs_prev(s) qs(s'). A failed move (``failure_statuses``) that
    did not reach its target adds ``failed_forward`` (negative) to n[s, a][target] and the same
    magnitude to n[s, a][BLOCKED]; likewise ``failed_reverse`` on the reverse row.

    Args:
        editor: The map being edited.
        prev_ids: Posterior ids at t-1, shape (k,).
        prev_probs: Posterior probabilities at t-1, shape (k,).
        ids: Posterior ids at t, shape (k',).
        probs: Posterior probabilities at t, shape (k',).
        action: Sector action taken.
        status: How the move ended.
        target_place_id: The place the planner aimed at, -1 if none.
        config: Model parameters.
    """
    n = config.body.sector_count
    rates = config.learning
    back = reverse_action(action, n)
    sources = top_hypotheses(prev_ids, prev_probs, config.learn_min_probability)
    arrivals = top_hypotheses(ids, probs, config.learn_min_probability)
    kw = {"max_targets": config.max_targets, "count_cap": config.count_cap}

    def factor(place_id: int, act: int, target: int) -> float:
        if not config.apply_b_factor:
            return 1.0
        return transition_probability(editor.row(place_id, act), target, config)

    for s, ps in sources:
        for t, pt in arrivals:
            if s == t:
                continue
            w = ps * pt
            editor.update_row(s, action, t, rates.experienced_forward * w * factor(s, action, t), **kw)
            editor.update_row(t, back, s, rates.experienced_reverse * w * factor(t, back, s), **kw)
    if status.value not in config.failure_statuses:
        return
    target = target_place_id if 0 <= target_place_id < editor.place_count else -1
    if target < 0 and sources:
        row = [(c, t) for t, c in editor.row(sources[0][0], action) if t != BLOCKED]
        target = max(row)[1] if row else -1
    arrived = float(probs[ids == target].sum()) if target >= 0 else 0.0
    if arrived >= 0.5:
        return
    for s, ps in sources:
        if s == target:
            continue
        w = ps * (1.0 - arrived)
        if target >= 0:
            editor.update_row(s, action, target, rates.failed_forward * w * factor(s, action, target), **kw)
            editor.update_row(target, back, s, rates.failed_reverse * w * factor(target, back, s), **kw)
            editor.update_row(target, back, BLOCKED, -rates.failed_reverse * w, **kw)
        editor.update_row(s, action, BLOCKED, -rates.failed_forward * w, **kw)


def top_hypotheses(ids: IntArray, probs: FloatArray, floor: float, limit: int = 3) -> list[tuple[int, float]]:
    """The first ``limit`` posterior entries with probability at least ``floor``, as ``(place_id, p)``."""
    return [(int(i), float(p)) for i, p in zip(ids[:limit], probs[:limit], strict=True) if p >= floor]
