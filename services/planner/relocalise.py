"""Re-localisation: while the belief is not localised, the move that best tells its hypotheses apart.

Pure: no I/O. The expected free energy of a move here is its epistemic value about *where the robot
is*: the mutual information between the true place among the top hypotheses and the next view
(``efe.relocalisation_gain``), less the expected collision cost.
"""

from __future__ import annotations

import math

import numpy as np

from schemas.belief import BeliefState
from schemas.planner import CandidateTerms, DecisionDiagnostics, DecisionStage, PlannerMode
from services.planner import efe
from services.planner.config import PlannerConfig
from services.planner.efe import choose_action
from services.planner.graph import PlaceGraph, first_place
from services.planner.plan import Plan, PlanContext, point, top_candidates


def nearly_localised(graph: PlaceGraph, belief: BeliefState, config: PlannerConfig) -> bool:
    """Whether the top places holding ``relocalise.local_mass`` of the posterior are all near the likeliest.

    A posterior split between neighbouring places (the robot is between them, or a long move widened
    the motion model) knows where the robot is; re-localising moves only help when the hypotheses
    are apart (``relocalise.local_radius_m``).
    """
    cfg = config.relocalise
    if not graph.has_place(belief.current_place_id):
        return False
    here = graph.index_of(belief.current_place_id)
    total = near = 0.0
    for p in belief.top_places:
        if not graph.has_place(p.place_id):
            continue
        i = graph.index_of(p.place_id)
        total += p.probability
        if math.hypot(graph.x_m[i] - graph.x_m[here], graph.y_m[i] - graph.y_m[here]) <= cfg.local_radius_m:
            near += p.probability
    return total > 0 and near >= cfg.local_mass * total


def plan_relocalise(ctx: PlanContext, config: PlannerConfig, rng: np.random.Generator) -> Plan | None:
    """The move that best disambiguates the top hypotheses (None when none is worth it).

    Returns:
        A RELOCALISE plan, or None with fewer than two hypotheses in the map, when no move's
        expected entropy reduction reaches ``relocalise.min_gain_nats``, or off the map.
    """
    graph, belief = ctx.graph, ctx.belief
    q = [(graph.index_of(p.place_id), p.probability) for p in belief.top_places if graph.has_place(p.place_id)]
    if len(q) < 2:
        return None
    w_c = config.efe.collision_weight
    gains = [efe.relocalisation_gain(graph, q, a, config.efe) for a in range(graph.action_count)]
    values = [mi - w_c * pb for mi, pb in gains]
    if max(mi for mi, _ in gains) < config.relocalise.min_gain_nats:
        return None
    k, probs = choose_action(values, config, rng)
    if not graph.has_place(belief.current_place_id):
        return None
    here = graph.index_of(belief.current_place_id)
    candidates: list[CandidateTerms] = []
    targets: list[int] = []
    for a, ((mi, pb), v) in enumerate(zip(gains, values, strict=True)):
        row = graph.row(here, a)
        target = here if a == graph.stay_action else first_place(row.outcomes if row else ())
        targets.append(target)
        candidates.append(CandidateTerms(action=a, target_place_id=graph.place_ids[target] if target >= 0 else -1,
                                         info_gain=mi, utility=0.0, collision_cost=w_c * pb, visits=0,
                                         value=v, probability=probs[a]))
    return Plan(PlannerMode.RELOCALISE, k, candidates[k].target_place_id, top_candidates(candidates, config),
                # a step along the sector from where the robot believes it is: the target place's
                # pose is only where the robot would be under one hypothesis (under another, a drive
                # of metres: measured up to 12 m per re-localising move)
                [point(*graph.sector_point(belief.believed.x_m, belief.believed.y_m, k))],
                reason=f"not localised over {len(q)} places: expected entropy reduction {gains[k][0]:.3f} nats",
                diagnostics=DecisionDiagnostics(stage=DecisionStage.RELOCALISE, info_gain_nats=gains[k][0],
                                                collision_cost_nats=w_c * gains[k][1], value_nats=values[k],
                                                hypotheses=len(q)))
