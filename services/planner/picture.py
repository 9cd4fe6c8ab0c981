"""A goal given as a picture: a belief over the places it may show, refined by fresh looks.

Pure: no I/O. The paper gives the goal as a preferred observation; perception says which places'
looks the picture resembles, each with a calibrated probability that the look was taken within
1 m of the picture (``ViewMatch.candidates``), and how the picture compares with the robot's
latest look (``ViewMatch.here``). This module keeps what the planner believes about the goal
between decisions (``PictureGoal``) and turns it into goal scores over places:

- **Hypotheses.** Candidate places closer than ``distinct_m`` to each other are one hypothesis
  (one spot of the building); its odds are those of its best place, ``p / (1 - p)``. The
  posterior of a hypothesis is its odds over ``1 + the sum of all odds`` (the 1 stands for "the
  goal is somewhere no look shows"), so two look-alike aisles that match equally share it.
- **Approach.** The places of the hypotheses whose odds reach half of the best one's are the
  goal places (score 1 at the best place of the best hypothesis, less for the others); the
  planner drives to the nearest (``aif._route_to_goal``).
- **Verification.** At a goal place the fresh look decides (``update``): the place's hypothesis
  takes the fresh look's odds; if its posterior reaches ``accept_probability`` the goal is
  reached there, if the look's probability is below ``reject_probability`` the place is proven
  wrong and dropped for the rest of the mission, else it is *checked*: no longer a goal place (the
  next hypothesis is tried) unless its posterior later reaches the acceptance level (the others
  having been dropped).
- **Search.** With no hypothesis worth a visit the planner explores, its information gain raised
  near the weak candidates by ``search_nats`` times their posterior (``search_bonus``): the
  preference over observations pulls the exploration to where the goal may be seen. Exploring
  everything without a verified goal ends the mission as *not found*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from schemas.perception import ViewMatch
from services.planner.config import PictureConfig
from services.planner.graph import FloatArray, PlaceGraph


def odds(p: float) -> float:
    """``p / (1 - p)``, capped at 1e6."""
    return min(1e6, p / max(1e-6, 1.0 - p))


@dataclass(frozen=True, slots=True)
class PictureGoal:
    """What the planner believes about a picture goal.

    Attributes:
        candidates: ``(place_id, probability)`` of the latest ``ViewMatch`` (places not dropped).
        rejected: Places proven wrong by a fresh look.
        checked: Places verified without a decision, with the fresh look's probability.
        accepted_place_id: The place verified as the goal at ``accepted_step`` (-1: none).
        accepted_step: The belief step of that verification.
        here_probability: The fresh look's probability at the last update (-1 unknown).
        posterior: The posterior of the verified hypothesis at the last check (for reasons).
        looks: Looks perception had at the last update.
    """

    candidates: tuple[tuple[int, float], ...] = ()
    rejected: frozenset[int] = frozenset()
    checked: dict[int, float] = field(default_factory=dict)
    accepted_place_id: int = -1
    accepted_step: int = -1
    here_probability: float = -1.0
    posterior: float = 0.0
    looks: int = 0


def hypotheses(graph: PlaceGraph, goal: PictureGoal, config: PictureConfig, *,
               override: tuple[int, float] | None = None) -> list[tuple[float, list[int]]]:
    """Candidate places grouped into hypotheses: ``(odds, place indices, best first)``, best odds first.

    Args:
        graph: The map (places not in it are left out).
        goal: The picture goal.
        config: ``distinct_m``, ``min_candidate_probability``.
        override: ``(place index, probability)`` of a fresh look: that place's hypothesis takes its odds.
    """
    items = []
    for place_id, p in goal.candidates:
        if place_id in goal.rejected or not graph.has_place(place_id) or p < config.min_candidate_probability:
            continue
        items.append((graph.index_of(place_id), goal.checked.get(place_id, p)))
    items.sort(key=lambda t: -t[1])
    groups: list[tuple[float, list[int]]] = []
    for index, p in items:
        for k, (o, members) in enumerate(groups):
            lead = members[0]
            if math.hypot(graph.x_m[index] - graph.x_m[lead], graph.y_m[index] - graph.y_m[lead]) <= config.distinct_m:
                members.append(index)
                groups[k] = (o, members)
                break
        else:
            groups.append((odds(p), [index]))
    if override is not None:
        index, p = override
        x, y = graph.x_m[index], graph.y_m[index]
        kept = []
        for o, members in groups:
            near = math.hypot(graph.x_m[members[0]] - x, graph.y_m[members[0]] - y) <= config.distinct_m
            if not near:
                kept.append((o, members))
        kept.append((odds(p), [index]))
        groups = kept
    groups.sort(key=lambda g: -g[0])
    return groups


def posterior_of(groups: list[tuple[float, list[int]]], index: int) -> float:
    """The posterior of the hypothesis holding place ``index`` (0 if none does)."""
    total = 1.0 + sum(o for o, _ in groups)
    return next((o / total for o, members in groups if index in members), 0.0)


def update(goal: PictureGoal, match: ViewMatch | None, graph: PlaceGraph, *, place_id: int, step: int,
           localised: bool, config: PictureConfig) -> PictureGoal:
    """The picture goal after a decision's ``ViewMatch``: new candidates, and the verdict of the fresh look.

    Args:
        goal: The goal before.
        match: Perception's reply for this decision (None: no reply, the goal is kept as it was).
        graph: The map.
        place_id: The robot's place (``BeliefState.current_place_id``).
        step: The belief step; the fresh look counts only if it is of this step.
        localised: Whether the belief is localised (a fresh look judges nothing otherwise).
        config: Thresholds.

    Returns:
        The new goal (``accepted_place_id`` is ``place_id`` when the goal is verified here).
    """
    if match is None:
        return goal
    candidates = tuple((c.place_id, c.probability) for c in match.candidates if c.place_id >= 0)
    goal = replace(goal, candidates=candidates, accepted_place_id=-1, looks=match.look_count,
                   here_probability=match.here.probability if match.here is not None else -1.0)
    here = match.here
    if here is None or here.step != step or not localised or not graph.has_place(place_id):
        return goal
    index = graph.index_of(place_id)
    scores = goal_scores(graph, goal, config)
    if scores[index] < 0.5:
        return goal
    groups = hypotheses(graph, goal, config, override=(index, here.probability))
    posterior = posterior_of(groups, index)
    if posterior >= config.accept_probability:
        return replace(goal, accepted_place_id=place_id, accepted_step=step, posterior=posterior)
    if here.probability < config.reject_probability:
        return replace(goal, rejected=goal.rejected | {place_id}, posterior=posterior)
    return replace(goal, checked={**goal.checked, place_id: here.probability}, posterior=posterior)


def goal_scores(graph: PlaceGraph, goal: PictureGoal, config: PictureConfig) -> FloatArray:
    """Goal score of every place, shape ``(graph.size,)``: the places worth driving to (see the module docstring).

    A checked place is a goal place again only when its hypothesis' posterior reaches
    ``accept_probability``.
    """
    score = np.zeros(graph.size)
    groups = hypotheses(graph, goal, config)
    if not groups:
        return score
    best = groups[0][0]
    total = 1.0 + sum(o for o, _ in groups)
    checked = {graph.index_of(p) for p in goal.checked if graph.has_place(p)}
    for o, members in groups:
        if o < config.approach_odds_share * best:
            continue
        posterior = o / total
        for rank, index in enumerate(members):
            if index in checked and posterior < config.accept_probability:
                continue
            p = dict(goal.candidates).get(graph.place_ids[index], 0.0)
            lead = dict(goal.candidates).get(graph.place_ids[members[0]], 1.0) or 1.0
            score[index] = max(score[index], (o / best) * (1.0 if rank == 0 else min(1.0, p / lead)))
    return score


def search_bonus(graph: PlaceGraph, goal: PictureGoal, config: PictureConfig) -> FloatArray:
    """Extra information gain (nats) of unvisited places near weak candidates, shape ``(graph.size,)``.

    ``search_nats`` times the posterior of the nearest hypothesis within ``distinct_m`` (of the
    hypotheses at least ``search_min_posterior`` likely): seeing from there may show the goal.
    """
    bonus = np.zeros(graph.size)
    groups = hypotheses(graph, goal, config)
    if not groups or config.search_nats <= 0:
        return bonus
    total = 1.0 + sum(o for o, _ in groups)
    unvisited = ~graph.visited[: graph.size]
    for o, members in groups:
        if o / total < config.search_min_posterior:
            continue
        for index in members:
            d = np.hypot(graph.x_m[: graph.size] - graph.x_m[index], graph.y_m[: graph.size] - graph.y_m[index])
            near = unvisited & (d <= config.distinct_m)
            bonus = np.where(near, np.maximum(bonus, config.search_nats * o / total), bonus)
    return bonus
