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
- **Verification.** Every fresh look is verified (``update``), wherever it is taken (a look on
  the way, or while searching, may be the first to see the goal): the robot's place's hypothesis
  takes the fresh look's odds; if its posterior reaches ``accept_probability`` the goal is
  reached there, once the local search it starts says so (*Look closer*). At a goal place, if
  the look's probability is below ``reject_probability`` the place is proven wrong and dropped
  for the rest of the mission, else it is *checked*: no longer a goal place (the next hypothesis
  is tried) unless its posterior later reaches the acceptance level (the others having been
  dropped).
- **Look closer.** Looks are taken where the map's places are, about ``step_m`` apart, and the
  colour signature falls off within a few decimetres (measured on warehouse_mini, a panorama:
  score 0.87 at the spot, 0.40 at 0.2 m, 0.22 at 0.5 m, 0.17 at 1 m, look-alike places 0.15-0.2),
  so the best look of an exploration is often 0.5 m from the picture's spot, neither accepted nor
  rejected. A fresh look at least ``refine_probability`` likely (not accepted) starts a local
  search (``Probe``): the next look goes where a model of the score around the spot fits the
  scores of the looks around best (``spot_estimate``: the places' best looks near where the search
  started, and the search's own), at most ``refine_max_m`` from the best look, until a look is
  accepted, ``refine_looks`` looks were taken (a look taken while the belief is not localised
  counts, but is no sample), or the model puts the spot within ``SPOT_DONE_M`` of a look the
  search took or a point it could not reach; then exploring goes on, and no search starts again
  within ``refine_radius_m`` of where one ended. A look at the acceptance level starts a search
  too (or goes on with the one under way), and ends the mission only where the search ends: at
  the best-scoring look at that level, or by going back to it for a fresh look (``Probe.held``);
  the acceptance level means "within 1 m", and the best look of the spot is the surer end
  (warehouse_small after two steps: looks 0.5-0.8 m from the spot passed 0.8, and the mission
  used to end at the first of them). The moves carry no action (they teach the belief no
  transition).
- **Search.** With no hypothesis worth a visit the planner explores, the information gain of
  unvisited places raised by ``search_nats`` (the goal's preference) times the probability that
  the goal is seen from there (``search_bonus``): near a weak candidate its posterior, elsewhere
  an even share of "no look shows it". The preference over observations pulls the exploration to
  where the goal may be seen, and keeps it going, after the lidar has nothing new to show, until
  every place was looked from. A place within ``STANDING_M`` of where a fresh look was taken
  (``PictureGoal.looked``) gets no bonus, visited or not: the robot never drives there (it stood
  there) and saw what a look there would show. Exploring everything without a verified goal ends
  the mission as *not found*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from schemas.perception import ViewMatch
from services.planner.config import PictureConfig
from services.planner.graph import STANDING_M, FloatArray, PlaceGraph


def odds(p: float) -> float:
    """``p / (1 - p)``, capped at 1e6."""
    return min(1e6, p / max(1e-6, 1.0 - p))


@dataclass(frozen=True, slots=True)
class Probe:
    """A local search for the spot of a promising fresh look (believed frame; see the module docstring).

    Attributes:
        best_xy: Where the best-scoring look of the search was taken.
        best_score: Its colour score (``LookCandidate.score``).
        tried: Where the search's looks were taken (the first: where it started), and the points
            it aimed at and could not reach (farther than half a step from where the move ended).
        left: Looks the search may still take.
        target: Where the next look is to be taken (None: the search is over).
        samples: ``(x, y, score)`` of the looks the search knows: the places' best looks near where
            it started, and its own.
        held: Where the best-scoring of the search's looks at the acceptance level was taken
            (None: none yet).
        held_score: Its score.
        returning: The search is over and the robot goes back to ``held``: the look there decides.
    """

    best_xy: tuple[float, float]
    best_score: float
    tried: tuple[tuple[float, float], ...]
    left: int
    target: tuple[float, float] | None = None
    samples: tuple[tuple[float, float, float], ...] = ()
    held: tuple[float, float] | None = None
    held_score: float = -1.0
    returning: bool = False


SAMPLE_RADIUS_STEPS = 5.0
"""Score samples within this many ``refine_step_m`` of the first look of a search are its samples."""
SPOT_GRID_M = 0.05
"""Grid of the candidate spots of ``spot_estimate``."""
SPOT_DONE_M = 0.1
"""A local search ends when the most likely spot is this close to one of its looks."""
TIE_BREAK = 1e-6
"""Squared-error units per square metre from the preferred point: breaks ties of ``spot_estimate`` only."""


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
        probe: The local search under way (None: none).
        probed: Where the local searches that ended had their best look.
        looked: Where the mission's fresh looks were taken while localised (believed frame).
    """

    candidates: tuple[tuple[int, float], ...] = ()
    rejected: frozenset[int] = frozenset()
    checked: dict[int, float] = field(default_factory=dict)
    accepted_place_id: int = -1
    accepted_step: int = -1
    here_probability: float = -1.0
    posterior: float = 0.0
    looks: int = 0
    probe: Probe | None = None
    probed: tuple[tuple[float, float], ...] = ()
    looked: tuple[tuple[float, float], ...] = ()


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
           localised: bool, config: PictureConfig, xy: tuple[float, float] | None = None) -> PictureGoal:
    """The picture goal after a decision's ``ViewMatch``: new candidates, and the verdict of the fresh look.

    Args:
        goal: The goal before.
        match: Perception's reply for this decision (None: no reply, the goal is kept as it was).
        graph: The map.
        place_id: The robot's place (``BeliefState.current_place_id``).
        step: The belief step; the fresh look counts only if it is of this step.
        localised: Whether the belief is localised (a fresh look judges nothing otherwise).
        config: Thresholds.
        xy: The robot's believed position (None: no local search, ``Probe``).

    Returns:
        The new goal (``accepted_place_id`` is ``place_id`` when the goal is verified here).
    """
    if match is None:
        return goal
    candidates = tuple((c.place_id, c.probability) for c in match.candidates if c.place_id >= 0)
    goal = replace(goal, candidates=candidates, accepted_place_id=-1, looks=match.look_count,
                   here_probability=match.here.probability if match.here is not None else -1.0)
    here = match.here
    if here is None or here.step != step:
        return goal
    if not localised or not graph.has_place(place_id):
        if goal.probe is not None:  # a look that cannot be placed: it costs the search one look, and is not a sample
            left = goal.probe.left - 1
            goal = replace(goal, probe=replace(goal.probe, left=left)) if left > 0 else \
                replace(goal, probe=None, probed=(*goal.probed, goal.probe.best_xy))
        return goal
    index = graph.index_of(place_id)
    if xy is not None:
        goal = replace(goal, looked=(*goal.looked, xy))
    at_goal_place = goal_scores(graph, goal, config)[index] >= 0.5
    groups = hypotheses(graph, goal, config, override=(index, here.probability))
    posterior = posterior_of(groups, index)
    accepted = posterior >= config.accept_probability
    if xy is not None and config.refine_looks > 0:
        scored = tuple((c.place_id, c.score) for c in match.candidates if c.place_id >= 0)
        searching = goal.probe is not None
        goal, decides = probe_step(goal, graph, score=here.score, probability=here.probability, xy=xy,
                                   config=config, scored=scored, posterior=posterior if accepted else 0.0)
        if accepted and (decides or not (searching or goal.probe is not None)):
            return replace(goal, accepted_place_id=place_id, accepted_step=step, posterior=posterior, probe=None)
    elif accepted:
        return replace(goal, accepted_place_id=place_id, accepted_step=step, posterior=posterior, probe=None)
    if not at_goal_place:
        return goal
    if here.probability < config.reject_probability:
        return replace(goal, rejected=goal.rejected | {place_id}, posterior=posterior)
    return replace(goal, checked={**goal.checked, place_id: here.probability}, posterior=posterior)


def probe_step(goal: PictureGoal, graph: PlaceGraph, *, score: float, probability: float, xy: tuple[float, float],
               config: PictureConfig, scored: tuple[tuple[int, float], ...] = (),
               posterior: float = 0.0) -> tuple[PictureGoal, bool]:
    """The local search after a fresh look at ``xy``: started, moved on, back to its best look, or ended.

    Args:
        goal: The goal.
        graph: The map (places' positions).
        score: The fresh look's colour score.
        probability: Its calibrated probability.
        xy: Where it was taken (believed).
        config: ``refine_*``.
        scored: ``(place_id, score)`` of the places' best looks (``ViewMatch.candidates``): a
            search starts with those near the look as its samples of the score.
        posterior: The look's posterior if it reaches the acceptance level, else 0 (``Probe.held``).

    Returns:
        The goal, and whether this look decides (the search is over and this is its best look at
        the acceptance level, or the look back at it): only then does an accepted look end the
        mission while a search is under way.
    """
    probe = goal.probe
    if probe is not None and probe.returning:  # the look back where the search's best accepted look was
        return replace(goal, probe=None, probed=(*goal.probed, probe.best_xy)), True
    if probe is None:
        if config.refine_looks <= 0 or (probability < config.refine_probability and posterior <= 0.0):
            return goal, False
        if any(math.hypot(xy[0] - px, xy[1] - py) <= config.refine_radius_m for px, py in goal.probed):
            return goal, False
        samples = [(float(graph.x_m[graph.index_of(pid)]), float(graph.y_m[graph.index_of(pid)]), s)
                   for pid, s in scored if graph.has_place(pid)]
        near = tuple((x, y, s) for x, y, s in samples
                     if math.hypot(x - xy[0], y - xy[1]) <= SAMPLE_RADIUS_STEPS * config.refine_step_m)
        probe = Probe(best_xy=xy, best_score=score, tried=(xy,), left=config.refine_looks,
                      samples=(*near, (xy[0], xy[1], score)))
    else:
        improved = score > probe.best_score
        missed = probe.target is not None and \
            math.hypot(xy[0] - probe.target[0], xy[1] - probe.target[1]) > 0.5 * config.refine_step_m
        tried = (*probe.tried, xy, probe.target) if missed and probe.target is not None else (*probe.tried, xy)
        probe = replace(probe, tried=tried, left=probe.left - 1,
                        best_xy=xy if improved else probe.best_xy, best_score=max(score, probe.best_score),
                        samples=(*probe.samples, (xy[0], xy[1], score)))
    at_best = posterior > 0.0 and score > probe.held_score
    if at_best:
        probe = replace(probe, held=xy, held_score=score)
    target = _next_probe(probe, config) if probe.left > 0 else None
    if target is not None:
        return replace(goal, probe=replace(probe, target=target)), False
    if at_best or probe.held is None:
        return replace(goal, probe=None, probed=(*goal.probed, probe.best_xy)), at_best
    return replace(goal, probe=replace(probe, target=probe.held, returning=True)), False


def spot_estimate(samples: tuple[tuple[float, float, float], ...], centre: tuple[float, float],
                  config: PictureConfig, *, prefer: tuple[float, float] | None = None) -> tuple[float, float] | None:
    """The most likely spot of the picture given the scores of looks around it, None without samples.

    The score of a look ``d`` metres from the spot is modelled as ``floor + rise * exp(-d / decay)``
    plus Gaussian noise (``spot_*``; ``floor``, the score of a look that does not show the spot,
    fitted for each spot). Candidate spots lie on a 0.05 m grid within ``spot_search_m`` of
    ``centre``; the one whose model fits the samples best (least squares) is returned, of equally
    good ones the nearest to ``prefer`` (default ``centre``): samples that do not tell where the
    spot is (all taken at one point) leave it there.
    """
    if not samples:
        return None
    pts = np.asarray(samples, dtype=np.float64)
    step = SPOT_GRID_M
    half = int(math.ceil(config.spot_search_m / step))
    offsets = np.arange(-half, half + 1) * step
    gx, gy = np.meshgrid(centre[0] + offsets, centre[1] + offsets)
    inside = np.hypot(gx - centre[0], gy - centre[1]) <= config.spot_search_m
    zx, zy = gx[inside], gy[inside]
    d = np.hypot(zx[:, None] - pts[None, :, 0], zy[:, None] - pts[None, :, 1])
    model = config.spot_rise * np.exp(-d / config.spot_decay_m)  # (spots, samples)
    floor = np.mean(pts[None, :, 2] - model, axis=1, keepdims=True)
    sse = np.sum((pts[None, :, 2] - floor - model) ** 2, axis=1)
    px, py = prefer if prefer is not None else centre
    best = int(np.argmin(sse + TIE_BREAK * ((zx - px) ** 2 + (zy - py) ** 2)))
    return float(zx[best]), float(zy[best])


def _next_probe(probe: Probe, config: PictureConfig) -> tuple[float, float] | None:
    """Where the next look of a local search goes: the most likely spot (``spot_estimate``), if new.

    At most ``refine_max_m`` from the best look, the spot searched within ``spot_search_m`` of
    where the search started; None (the search is over) when that point is within
    ``SPOT_DONE_M`` of a look the search took or a point it could not reach.
    """
    spot = spot_estimate(probe.samples, probe.tried[0], config, prefer=probe.best_xy)
    if spot is None:
        return None
    bx, by = probe.best_xy
    dx, dy = spot[0] - bx, spot[1] - by
    gap = math.hypot(dx, dy)
    if gap > config.refine_max_m:
        spot = (bx + dx * config.refine_max_m / gap, by + dy * config.refine_max_m / gap)
    if any(math.hypot(spot[0] - tx, spot[1] - ty) < SPOT_DONE_M for tx, ty in probe.tried):
        return None
    return spot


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
    """Extra information gain (nats) of unvisited places while searching for the picture, shape ``(graph.size,)``.

    Two terms, the larger counts: near a weak candidate, ``search_nats`` times the posterior of the
    nearest hypothesis within ``distinct_m`` (of the hypotheses at least ``search_min_posterior``
    likely): seeing from there may show the goal. Everywhere else, the mass of "the goal is where
    no look shows" (``posterior_of``'s 1) spread evenly over the unvisited places, times
    ``search_nats`` (the goal's preference: the look there may show it). A look shows the picture's spot only from
    a few decimetres (``Look closer``), and the lidar's novelty is spent long before every such spot
    was looked at: without this term the exploration ends "complete" with places never visited next
    to the spot (measured on warehouse_mini: a picture 0.2 m from a rack corner, unvisited places
    0.53 and 0.61 m from it, no look nearer than 1.2 m, "not found").
    """
    bonus = np.zeros(graph.size)
    if config.search_nats <= 0:
        return bonus
    groups = hypotheses(graph, goal, config)
    total = 1.0 + sum(o for o, _ in groups)
    unvisited = ~graph.visited[: graph.size]
    left = int(unvisited.sum())
    if left:
        bonus = np.where(unvisited, config.search_nats / total / left, bonus)
    for o, members in groups:
        if o / total < config.search_min_posterior:
            continue
        for index in members:
            d = np.hypot(graph.x_m[: graph.size] - graph.x_m[index], graph.y_m[: graph.size] - graph.y_m[index])
            near = unvisited & (d <= config.distinct_m)
            bonus = np.where(near, np.maximum(bonus, config.search_nats * o / total), bonus)
    return np.where(looked_from(graph, goal.looked), 0.0, bonus)


def looked_from(graph: PlaceGraph, looked: tuple[tuple[float, float], ...]) -> npt.NDArray[np.bool_]:
    """Places within ``STANDING_M`` of where a fresh look was taken, shape ``(graph.size,)``.

    Such a place may stay unvisited (the belief put the robot at a neighbouring place), but the
    planner never drives there (it is where the robot stood) and its look was taken: without this
    its search bonus pulled the robot back each time it stepped away (warehouse_large, a front
    picture: 33 decisions between two places 0.5 m apart, drawn by an unvisited place 0.1 m from
    one of them, until the 100-decision limit and two interventions).
    """
    near = np.zeros(graph.size, dtype=bool)
    if not looked:
        return near
    pts = np.asarray(looked, dtype=np.float64)
    x, y = graph.x_m[: graph.size], graph.y_m[: graph.size]
    for lx, ly in pts:
        near |= np.hypot(x - lx, y - ly) <= STANDING_M
    return near
