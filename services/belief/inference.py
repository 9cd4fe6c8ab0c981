"""Inference over places (Eq. 1 of de Tinguy et al., ICCAS 2025): where the robot is after one move and one view.

Pure: no I/O, no clock, no logging. ``infer`` returns the sparse posterior; ``view_conflict`` says when a
view is explained far better elsewhere (a kidnap sign).

Glossary (pymdp notation, allowed in this module and ``learning``):
    s, s'     places (hidden states) at t-1 and t; ``mu_s`` the pose of place s (believed frame).
    qs        posterior Q(s_t) over places, kept sparse: ``(ids, probs)``, sorted by probability.
    A_o       view likelihood P(o | s) = (a_s[o] + alpha) / (sum_v a_s[v] + alpha (V + 1)): the expected
              value of a Dirichlet with counts a_s (``view_counts``) and prior alpha (``view_prior``)
              over the V known views plus "a view not seen yet".
    A_p       motion kernel: the likelihood of the measured displacement Delta if the robot went from s
              to s', exp(-|mu_s' - (mu_s + off + Delta)|^2 / 2 sigma^2) + eps (``pose_outlier``), with
              off the robot's offset from its place at t-1 and sigma growing with |Delta|. A Gaussian,
              not a hard identity, so views can move the belief, and eps keeps teleports possible.
    B         transition prior P(s' | s, a) from the row's Dirichlet counts n (BLOCKED means s' = s),
              mixed with a share rho = max(min_mix, c0 / (c0 + sum n)) spread over the candidates.

Inference (Eq. 1, one step, in log space):
    log qs(s') = log A_o(o | s') + logsumexp_s [log qs_prev(s) + w_B log B(s' | s, a) + log A_p(s' | s)] - Z
over a candidate set: the previous support, the places near each hypothesis' predicted pose (within three
sigmas, at most ``max_search_radius_m``), their
learned targets and the places that have shown the observed view (so vision can re-localise anywhere).
"""

from __future__ import annotations

import math

import numpy as np

from services.belief.config import BeliefConfig
from services.belief.graph import BLOCKED, FloatArray, IntArray, MapEditor, row_total


def infer(editor: MapEditor, q_ids: IntArray, q_probs: FloatArray, *, offset: FloatArray,
          displacement: FloatArray, action: int | None, view_id: int, view_count: int,
          predicted: tuple[float, float], config: BeliefConfig) -> tuple[IntArray, FloatArray]:
    """Posterior over places after one move and one view (Eq. 1), sparse.

    Args:
        editor: The map (including places added in this step).
        q_ids: Previous posterior ids, shape (k,).
        q_probs: Previous posterior probabilities, shape (k,), sum 1.
        offset: Robot position minus the pose of its most probable place at t-1, shape (2,), metres.
        displacement: Measured displacement Delta in the believed frame, shape (2,), metres.
        action: Sector action taken, or None (STAY, no move, unknown): then B is uniform.
        view_id: Observed view id, -1 for no visual evidence.
        view_count: Views known to perception (V).
        predicted: Dead-reckoned believed position (x, y), metres.
        config: Model parameters.

    Returns:
        ``(ids, probs)``: at most ``max_support`` places, most probable first, probabilities sum to 1.
    """
    sigma = config.pose_sigma_m + config.odometry_noise_fraction * float(np.hypot(*displacement))
    radius = min(3.0 * sigma, config.max_search_radius_m)  # bounded work, whatever the displacement
    xy = editor.xy
    src = np.asarray(q_ids, dtype=np.int64)
    src_p = np.asarray(q_probs, dtype=np.float64)
    pred = xy[src] + offset + displacement
    candidates: set[int] = set(src.tolist())
    for i in range(len(src)):
        if i == 0 or src_p[i] >= 1e-3:
            candidates.update(editor.near(float(pred[i, 0]), float(pred[i, 1]), radius))
            if action is not None:
                candidates.update(t for t, _ in editor.row(int(src[i]), action) if t != BLOCKED)
    candidates.update(editor.near(predicted[0], predicted[1], radius))
    if view_id >= 0 and config.view_candidates:
        candidates.update(editor.places_with_view(view_id, config.view_candidates))
    cand = np.array(sorted(candidates), dtype=np.int64)

    d2 = np.sum((xy[cand][None, :, :] - pred[:, None, :]) ** 2, axis=2)
    log_kernel = np.log(np.exp(-0.5 * d2 / (sigma * sigma)) + config.pose_outlier)
    log_b = _log_transition(editor, src, cand, action, config)
    with np.errstate(divide="ignore"):
        log_src = np.log(src_p)
    log_joint = log_src[:, None] + config.transition_weight * log_b + log_kernel
    log_prior = _logsumexp(log_joint, axis=0)

    log_post = log_prior
    if view_id >= 0:
        hits, totals = editor.view_terms(cand, view_id)
        alpha = config.view_prior
        known = max(view_count, view_id + 1)
        log_post = log_post + np.log(hits + alpha) - np.log(totals + alpha * (known + 1))
    log_post = log_post - _logsumexp(log_post, axis=0)
    post = np.exp(log_post)
    order = np.argsort(-post, kind="stable")[: config.max_support]
    ids, probs = cand[order], post[order]
    keep = probs >= config.min_probability
    keep[0] = True
    ids, probs = ids[keep], probs[keep]
    probs = probs / probs.sum()
    assert np.all(np.isfinite(probs)) and abs(probs.sum() - 1.0) < 1e-9
    return ids, probs


def local_mass(xy: FloatArray, ids: IntArray, probs: FloatArray, *, radius_m: float) -> float:
    """Posterior mass of the places within ``radius_m`` of the most probable one (``ids[0]``).

    Args:
        xy: Place poses, shape (N, 2), metres.
        ids: Posterior support, most probable first, shape (k,).
        probs: Their probabilities, shape (k,), sum 1.
        radius_m: Radius of one hypothesis, metres.

    Examples:
        >>> import numpy as np
        >>> xy = np.array([[0.0, 0.0], [0.5, 0.0], [5.0, 0.0]])
        >>> local_mass(xy, np.array([0, 1, 2]), np.array([0.5, 0.3, 0.2]), radius_m=1.0)
        0.8
    """
    if len(ids) == 0:
        return 0.0
    d = np.hypot(*(xy[ids] - xy[ids[0]]).T)
    return float(np.clip(probs[d <= radius_m].sum(), 0.0, 1.0))


def view_conflict(editor: MapEditor, place: int, view_id: int, view_count: int, config: BeliefConfig) -> bool:
    """Whether a known view is explained far better by a place away from ``place`` (a kidnap sign).

    True when some place that has shown ``view_id`` and lies farther than the influence radius from
    ``place`` has A_o(view | that place) >= ``view_conflict_ratio`` * A_o(view | place). The posterior
    alone cannot see this when every local hypothesis is equally bad; the belief then counts as lost
    (learning frozen) until the views agree with the inferred place again.
    """
    if view_id < 0 or config.view_conflict_ratio <= 0:
        return False
    others = np.array(editor.places_with_view(view_id, max(1, config.view_candidates)), dtype=np.int64)
    if len(others) == 0:
        return False
    far = np.hypot(*(editor.xy[others] - editor.xy[place]).T) > config.influence_radius_m
    if not np.any(far):
        return False
    ids = np.concatenate([[place], others[far]])
    hits, totals = editor.view_terms(ids, view_id)
    alpha = config.view_prior
    known = max(view_count, view_id + 1)
    likelihood = (hits + alpha) / (totals + alpha * (known + 1))
    return bool(likelihood[1:].max() >= config.view_conflict_ratio * likelihood[0])


def _log_transition(editor: MapEditor, src: IntArray, cand: IntArray, action: int | None,
                    config: BeliefConfig) -> FloatArray:
    """The log transition prior log B(s' | s, a) for every source (rows) and candidate (columns), shape (k, m)."""
    m = len(cand)
    out = np.full((len(src), m), -math.log(m))
    if action is None:
        return out
    position = {int(c): j for j, c in enumerate(cand)}
    for i, s in enumerate(src):
        row = editor.row(int(s), action)
        total = row_total(row)
        if total <= 0:
            continue
        rho = max(config.min_transition_mix, config.transition_prior / (config.transition_prior + total))
        b = np.full(m, rho / m)
        for target, count in row:
            j = position.get(int(s) if target == BLOCKED else target)
            if j is not None:
                b[j] += (1.0 - rho) * count / total
        out[i] = np.log(b)
    return out


def _logsumexp(x: FloatArray, *, axis: int) -> FloatArray:
    peak = np.max(x, axis=axis, keepdims=True)
    peak = np.where(np.isfinite(peak), peak, 0.0)
    return np.log(np.sum(np.exp(x - peak), axis=axis)) + np.squeeze(peak, axis=axis)
