"""The planner core: one decision from the map, the belief state and the mission.

Pure: no bus, clock, files, logging or global RNG; the generator of a decision is
``np.random.default_rng((config.seed, belief.step))``. Strategies are plain callables chosen by name
(``PlannerConfig.strategy``) from ``STRATEGIES``: ``"aif"`` (expected free energy + MCTS, this
module) and ``"frontier"`` (the explore_lite-like baseline, ``frontier.py``). Both return a ``Plan``;
the adapter turns it into ``Decision`` and ``MoveTo`` and stamps the latency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra

from schemas.base import Point2D
from schemas.belief import BeliefState
from schemas.geometry import sector_toward
from schemas.planner import CandidateTerms, PlannerMode
from services.planner import efe, goal_field
from services.planner.config import PlannerConfig
from services.planner.efe import UNKNOWN
from services.planner.errors import UnknownStrategy
from services.planner.frontier import plan_frontier
from services.planner.graph import BLOCKED, FloatArray, PlaceGraph
from services.planner.mcts import SearchParams, SearchProblem, search
from services.planner.plan import Goal, Plan, PlanContext, PlanningStrategy

LAST_RESORT_PROBABILITY = 1e-4
"""A goal no transition of at least ``efe.explore_probability`` leads to is routed over any this likely."""
ISLAND_EXIT_M = 2.0
"""Farthest visited place a robot whose place leads nowhere drives to directly, metres."""


def _pt(x: float, y: float) -> Point2D:
    return Point2D(x_m=float(x), y_m=float(y))


def _stay_plan(belief: BeliefState, mode: PlannerMode, stay: int, reason: str) -> Plan:
    return Plan(mode, stay, belief.current_place_id, waypoints=[_pt(belief.believed.x_m, belief.believed.y_m)],
                reason=reason)


def _choose(values: list[float], config: PlannerConfig, rng: np.random.Generator) -> tuple[int, list[float]]:
    probs = efe.softmax(values, config.mcts.precision)
    if config.mcts.sample_action:
        cum = np.cumsum(probs)
        k = int(np.searchsorted(cum, rng.random() * cum[-1], side="right"))
        return min(k, len(values) - 1), probs
    return int(np.argmax(values)), probs


def _waypoint(graph: PlaceGraph, belief: BeliefState, action: int, target: int) -> Point2D:
    if target >= 0:
        return _pt(graph.x_m[target], graph.y_m[target])
    x, y = graph.sector_point(belief.believed.x_m, belief.believed.y_m, action)
    return _pt(x, y)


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
    if goal.view_id >= 0:
        return efe.view_goal_score(graph, goal.view_id)
    if goal.believed_xy_m is not None:
        x, y = goal.believed_xy_m
        return efe.pose_goal_score(graph, x, y, sigma_m=config.efe.goal_pose_sigma_m)
    return np.zeros(graph.size)


def _time_value(distance: FloatArray, cost: float, gamma: float, max_depth: int) -> FloatArray:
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
        floor = _time_value(beyond, time_cost, gamma, depth)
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
            leaf += _time_value(beyond, time_cost, gamma, depth)
    if w_p > 0:
        goal_distance = goal_field.distance_to(cg, np.flatnonzero(score >= config.efe.goal_reached_score))
        leaf += _time_value(goal_distance, w_p, gamma, depth)
    return Fields(ig, score, leaf, goal_distance, novelty_distance)


def _snap_pose_goal(graph: PlaceGraph, score: FloatArray, xy: tuple[float, float],
                    config: PlannerConfig) -> FloatArray:
    """A pose goal with no place close enough to score as the goal: the nearest visited place stands in.

    Within ``efe.goal_pose_snap_m`` of the pose (a pose between places, or beside the place where
    the panorama was taken, drift having moved it): the path leads there and then to the pose
    itself (``plan_known_path``). The goal is reached by the unsnapped scores only.
    """
    visited = np.flatnonzero(graph.visited[: graph.size])
    if visited.size == 0:
        return score
    d = np.hypot(graph.x_m[visited] - xy[0], graph.y_m[visited] - xy[1])
    k = int(np.argmin(d))
    if d[k] > config.efe.goal_pose_snap_m:
        return score
    out = score.copy()
    out[visited[k]] = 1.0
    return out


def _leave_island(graph: PlaceGraph, belief: BeliefState, root: int) -> Plan | None:
    """A direct move to the nearest visited place no transition from ``root`` leads to (None if none near).

    The robot's place can end up an island: every sector there gathered BLOCKED counts (it stood
    close to a rack) and only its neighbours link back. No path then leads anywhere, whatever the
    goal; a person would just drive to the next known spot. The move is a sector move, so the
    belief learns the transition (or, if it fails, that it is blocked).
    """
    cg = goal_field.confident_graph(graph, min_probability=LAST_RESORT_PROBABILITY)
    island = np.zeros(graph.size, dtype=bool)
    island[goal_field.reachable_from(cg, root)] = True
    others = np.flatnonzero(graph.visited[: graph.size] & ~island)
    if others.size == 0:
        return None
    x, y = belief.believed.x_m, belief.believed.y_m
    d = np.hypot(graph.x_m[others] - x, graph.y_m[others] - y)
    k = int(np.argmin(d))
    if d[k] > ISLAND_EXIT_M:
        return None
    target = int(others[k])
    return _direct_move(graph, belief, (float(graph.x_m[target]), float(graph.y_m[target])), graph.place_ids[target],
                        reason=f"no transition leads on from place {belief.current_place_id}: a direct move to "
                               f"place {graph.place_ids[target]}, {d[k]:.2f} m away")


def _direct_move(graph: PlaceGraph, belief: BeliefState, xy: tuple[float, float], target_place_id: int, *,
                 reason: str) -> Plan:
    """A goal-mode move straight to ``xy`` as the sector action pointing there (its only candidate)."""
    sectors = graph.action_count - 1
    action = sector_toward(xy[0] - belief.believed.x_m, xy[1] - belief.believed.y_m, sectors)
    only = CandidateTerms(action=action, target_place_id=target_place_id, info_gain=0.0, utility=0.0,
                          collision_cost=0.0, visits=0, value=0.0, probability=1.0)
    return Plan(PlannerMode.GOAL, action, target_place_id, [only], [_pt(*xy)], reason=reason)


def _nearly_localised(graph: PlaceGraph, belief: BeliefState, config: PlannerConfig) -> bool:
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


def _relocalise(ctx: PlanContext, config: PlannerConfig, rng: np.random.Generator) -> Plan | None:
    graph, belief = ctx.graph, ctx.belief
    q = [(graph.index_of(p.place_id), p.probability) for p in belief.top_places if graph.has_place(p.place_id)]
    if len(q) < 2:
        return None
    w_c = config.efe.collision_weight
    gains = [efe.relocalisation_gain(graph, q, a, config.efe) for a in range(graph.action_count)]
    values = [mi - w_c * pb for mi, pb in gains]
    if max(mi for mi, _ in gains) < config.relocalise.min_gain_nats:
        return None
    k, probs = _choose(values, config, rng)
    if not graph.has_place(belief.current_place_id):
        return None
    here = graph.index_of(belief.current_place_id)
    candidates: list[CandidateTerms] = []
    targets: list[int] = []
    for a, ((mi, pb), v) in enumerate(zip(gains, values, strict=True)):
        row = graph.row(here, a)
        target = here if a == graph.stay_action else _first_place(row.outcomes if row else ())
        targets.append(target)
        candidates.append(CandidateTerms(action=a, target_place_id=graph.place_ids[target] if target >= 0 else -1,
                                         info_gain=mi, utility=0.0, collision_cost=w_c * pb, visits=0,
                                         value=v, probability=probs[a]))
    return Plan(PlannerMode.RELOCALISE, k, candidates[k].target_place_id, _top(candidates, config),
                # a step along the sector from where the robot believes it is: the target place's
                # pose is only where the robot would be under one hypothesis (under another, a drive
                # of metres: measured up to 12 m per re-localising move)
                [_pt(*graph.sector_point(belief.believed.x_m, belief.believed.y_m, k))],
                reason=f"not localised over {len(q)} places: expected entropy reduction {gains[k][0]:.3f} nats")


def _first_place(outcomes: tuple[int, ...]) -> int:
    for o in outcomes:
        if o != BLOCKED:
            return o
    return BLOCKED


def _top(candidates: list[CandidateTerms], config: PlannerConfig) -> list[CandidateTerms]:
    if len(candidates) <= config.max_candidates:
        return candidates
    keep = sorted(candidates, key=lambda c: -c.value)[: config.max_candidates]
    return sorted(keep, key=lambda c: c.action)


def plan_aif(ctx: PlanContext, config: PlannerConfig) -> Plan:
    """Decide by expected free energy and MCTS on the belief's map.

    Order: re-localise while not localised; stop when the goal is reached; plan toward a known goal
    (exploration weight ``goal_exploration_weight``, 0 by default) or explore (information gain
    only) while there is no goal or it is not known/reachable; stop when no reachable place offers
    information gain above ``efe.min_info_gain_nats``.

    Args:
        ctx: Map, belief state and goal.
        config: Planner configuration.

    Returns:
        The plan (action, target, per-candidate terms, waypoints), or a done plan.
    """
    graph, belief, goal = ctx.graph, ctx.belief, ctx.goal
    rng = np.random.default_rng((config.seed, belief.step))
    goal_place = -1
    stay = graph.stay_action
    if not graph.has_place(belief.current_place_id):
        return _stay_plan(belief, PlannerMode.EXPLORE, stay,
                          f"place {belief.current_place_id} is not in the map yet: stay and look")
    if not belief.localised and config.relocalise.enabled and not _nearly_localised(graph, belief, config):
        plan = _relocalise(ctx, config, rng)
        if plan is not None:
            return plan
    root = graph.index_of(belief.current_place_id)
    cfg = config.efe
    score = goal_scores(graph, goal, config)
    goal_known = goal.kind == "reach" and bool(np.any(score >= cfg.goal_reached_score))
    if goal_known and score[root] >= cfg.goal_reached_score and belief.localised:
        return Plan(PlannerMode.GOAL, -1, belief.current_place_id, done=True,
                    reason=f"goal reached at place {belief.current_place_id} (score {score[root]:.2f})")
    if goal.kind == "reach" and not goal_known and goal.view_id < 0 and goal.believed_xy_m is not None:
        score = _snap_pose_goal(graph, score, goal.believed_xy_m, config)
        goal_known = bool(np.any(score >= cfg.goal_reached_score))
        if goal_known and score[root] >= cfg.goal_reached_score:  # at the stand-in place: on to the pose
            gx, gy = goal.believed_xy_m
            gap = math.hypot(gx - belief.believed.x_m, gy - belief.believed.y_m)
            if gap <= cfg.goal_pose_sigma_m * math.sqrt(2.0 * math.log(2.0)):
                return Plan(PlannerMode.GOAL, -1, belief.current_place_id, done=True,
                            reason=f"goal reached: {gap:.2f} m from the goal pose")
            return _direct_move(graph, belief, (gx, gy), belief.current_place_id,
                                reason=f"goal: from place {belief.current_place_id}, the nearest to the goal "
                                       f"pose, {gap:.2f} m to the pose")
    cg = goal_field.confident_graph(graph, min_probability=cfg.confident_probability)
    explore_w = goal.exploration_weight if goal.exploration_weight is not None else cfg.exploration_weight
    if goal_known:
        w_p = goal.preference_weight if goal.preference_weight is not None else cfg.preference_weight
        w_e = goal.exploration_weight if goal.exploration_weight is not None else cfg.goal_exploration_weight
        fields = compute_fields(graph, cg, score, w_e=w_e, w_p=w_p, time_cost=0.0, config=config)
        # no confident way there: try the doubtful transitions exploration uses, then any (a robot
        # boxed in by BLOCKED counts tries its least blocked move); else explore for a way
        for floor in (cfg.explore_probability, LAST_RESORT_PROBABILITY):
            if np.isfinite(fields.goal_distance[root]):
                break
            loose = goal_field.confident_graph(graph, min_probability=floor)
            loose_fields = compute_fields(graph, loose, score, w_e=w_e, w_p=w_p, time_cost=0.0, config=config)
            if np.isfinite(loose_fields.goal_distance[root]):
                cg, fields = loose, loose_fields
        goal_known = bool(np.isfinite(fields.goal_distance[root]))
        if not goal_known:
            plan = _leave_island(graph, belief, root)
            if plan is not None:
                return plan
    if goal_known:
        mode = PlannerMode.GOAL
        time_cost = 0.0
        if w_e == 0 and belief.localised and math.isfinite(fields.goal_distance[root]):
            plan = plan_known_path(ctx, config, root=root, cg=cg, fields=fields, w_p=w_p)
            if plan is not None:
                return plan
    else:
        mode = PlannerMode.EXPLORE
        w_p = 0.0
        w_e = explore_w if explore_w > 0 else 1.0
        time_cost = cfg.explore_step_cost_nats
        lidar = efe.novelty_known(graph)
        bound = cfg.min_novelty_gain_nats if lidar else cfg.min_info_gain_nats
        if lidar and time_cost > 0:
            cg = goal_field.confident_graph(graph, min_probability=cfg.explore_probability,
                                            risk_steps=cfg.collision_weight / time_cost)
        commit = -1
        if lidar and graph.has_place(ctx.previous_goal_place_id):
            commit = graph.index_of(ctx.previous_goal_place_id)
        fields = compute_fields(graph, cg, score, w_e=w_e, w_p=0.0, time_cost=time_cost, config=config,
                                nonadditive=lidar, commit=commit)
        reachable = goal_field.reachable_from(cg, root)
        best = float(fields.info_gain[reachable].max()) if reachable.size else 0.0
        if best < bound:
            what = "goal not found: " if goal.kind == "reach" else ""
            return Plan(mode, -1, -1, done=True,
                        reason=f"{what}exploration complete: no reachable place offers information gain "
                               f"above {bound:g} nats (best {best:.3f})")
        if lidar:
            gain = np.where(fields.info_gain >= bound, w_e * fields.info_gain, -np.inf)
            if config.efe.explore_by_path:
                plan = plan_explore_path(ctx, config, root=root, cg=cg, fields=fields, gain=gain,
                                         time_cost=time_cost, w_e=w_e)
                if plan is not None:
                    return plan
            goal_place = _best_target(cg, root, gain, time_cost)
    gamma = config.mcts.discount
    if w_p > 0:
        ln_c, pref = efe.log_preference(fields.goal_score), w_p
    else:
        ln_c, pref = np.full(graph.size, -1.0), time_cost
    worst = -pref / (1.0 - gamma) if gamma < 1 else -pref * config.mcts.max_depth * 4
    problem = SearchProblem(
        graph=graph, root=root, info_gain=fields.info_gain.tolist(), ln_preference=ln_c.tolist(),
        leaf_value=fields.leaf_value.tolist(),
        unknown_terms=efe.unknown_terms(cfg, ln_c_unknown=-1.0 if pref > 0 else 0.0),
        unknown_leaf_value=worst, w_e=w_e, w_p=pref, w_c=cfg.collision_weight,
        transition_info_weight=cfg.transition_info_weight, stay_allowed=mode is PlannerMode.GOAL,
        nonadditive=fields.floor_value is not None,
        floor_value=fields.floor_value.tolist() if fields.floor_value is not None else None)
    params = SearchParams(config.mcts.num_simulations, config.mcts.max_depth, gamma,
                          config.mcts.exploration_constant)
    result = search(problem, params, rng)
    values = [m.value for m in result.moves]
    if problem.nonadditive:  # next-best-view: the best move, not a sample (a sample undoes the commitment)
        k, probs = int(np.argmax(values)), efe.softmax(values, config.mcts.precision)
    else:
        k, probs = _choose(values, config, rng)
    candidates = [
        CandidateTerms(action=m.action, target_place_id=graph.place_ids[m.target] if m.target >= 0 else -1,
                       info_gain=w_e * m.terms.info_gain, utility=pref * m.terms.utility,
                       collision_cost=cfg.collision_weight * m.terms.collision, visits=m.visits,
                       value=m.value, probability=p)
        for m, p in zip(result.moves, probs, strict=True)
    ]
    chosen = result.moves[k]
    target = chosen.target if chosen.target not in (UNKNOWN, BLOCKED) else -1
    reason = (f"{mode.value}: {result.simulations} simulations, depth {result.depth_reached}, "
              f"value {chosen.value:.3f}")
    if mode is PlannerMode.GOAL and math.isfinite(fields.goal_distance[root]):
        reason += f", goal {fields.goal_distance[root]:.1f} steps away"
    if goal_place >= 0:
        reason += f", heading for place {graph.place_ids[goal_place]} (ig {fields.info_gain[goal_place]:.2f})"
    return Plan(mode, chosen.action, graph.place_ids[target] if target >= 0 else -1, _top(candidates, config),
                [_waypoint(graph, belief, chosen.action, target)], reason=reason,
                goal_place_id=graph.place_ids[goal_place] if goal_place >= 0 else -1)


def one_step_values(graph: PlaceGraph, root: int, fields: Fields, *, w_p: float,
                    config: PlannerConfig, w_e: float = 0.0) -> list[tuple[int, int, float, efe.Terms]]:
    """Value of every action from ``root`` with the field as the value of what follows.

    ``value(a) = w_e IG(root, a) + w_p U(root, a) - w_c P(BLOCKED) + gamma sum_o B[o | root, a] leaf(o)``,
    BLOCKED valued at ``leaf(root)``, ``leaf`` the goal or novelty field (``compute_fields``, nats).
    With no information gain (``w_e`` 0) the goal field is the exact value of the rest of the path,
    so a depth-one look-ahead equals the tree search, at the cost of one row per action.

    Returns:
        ``(action, most likely place index or -1, value in nats, unweighted terms)`` for every
        action with a row (STAY excluded).
    """
    cfg = config.efe
    gamma = config.mcts.discount
    ln_c = efe.log_preference(fields.goal_score)
    leaf = fields.leaf_value
    out: list[tuple[int, int, float, efe.Terms]] = []
    for a in range(graph.action_count):
        row = graph.row(root, a)
        if a == graph.stay_action or row is None:
            continue
        terms = efe.row_terms(row, root, fields.info_gain, ln_c, frozenset({root}), transition_info_weight=0.0)
        ahead = sum(p * leaf[root if o == BLOCKED else o] for o, p in zip(row.outcomes, row.probabilities,
                                                                            strict=True))
        value = terms.value(w_e=w_e, w_p=w_p, w_c=cfg.collision_weight) + gamma * ahead
        out.append((a, _first_place(row.outcomes), value, terms))
    return out


def plan_known_path(ctx: PlanContext, config: PlannerConfig, *, root: int, cg: goal_field.ConfidentGraph,
                    fields: Fields, w_p: float) -> Plan | None:
    """Approach a known goal along the cheapest confident path of the map (any distance).

    Used when the goal is known, the belief localised and the exploration weight 0: the expected
    free energy then has no epistemic term and its best policy is the path that minimises the goal
    field (``goal_field.distance_to``), however far beyond the search horizon the goal lies. The
    path's places (and, for a pose goal, the pose itself after the last place) are sent as the
    waypoints of one ``MoveTo``, cut after ``goal_path_max_m`` of travel so the belief observes on
    the way; the next decision plans again from where the robot then is. The route is the cheapest
    over ``goal_field.metric_graph`` (short in metres, then sure). The plan's action and target are
    the first hop's (the adapter sends a multi-waypoint move with action -1: it is no single
    sector move, so the belief learns no transition from it). Candidates report the depth-one
    values of ``one_step_values``.

    Returns:
        The plan, or None when no path leaves ``root``.
    """
    graph, belief, goal = ctx.graph, ctx.belief, ctx.goal
    goals = np.flatnonzero(fields.goal_score >= config.efe.goal_reached_score)
    metric = goal_field.metric_graph(cg, graph.x_m, graph.y_m, step_m=graph.step_m)
    path = goal_field.shortest_path(metric, root, goals)
    if len(path) < 2:
        return None
    waypoints: list[Point2D] = []
    travelled = 0.0
    x0, y0 = belief.believed.x_m, belief.believed.y_m
    last = root
    for node in path[1:]:
        x, y = float(graph.x_m[node]), float(graph.y_m[node])
        hop = math.hypot(x - x0, y - y0)
        if waypoints and travelled + hop > config.goal_path_max_m:
            break
        waypoints.append(_pt(x, y))
        travelled += hop
        x0, y0, last = x, y, node
    if last == path[-1] and goal.believed_xy_m is not None and goal.view_id < 0:
        gx, gy = goal.believed_xy_m
        if math.hypot(gx - x0, gy - y0) > config.move_tolerance_m:
            waypoints.append(_pt(gx, gy))
    moves = one_step_values(graph, root, fields, w_p=w_p, config=config)
    probs = efe.softmax([v for _, _, v, _ in moves], config.mcts.precision)
    candidates = [
        CandidateTerms(action=a, target_place_id=graph.place_ids[t] if t >= 0 else -1, info_gain=0.0,
                       utility=w_p * terms.utility, collision_cost=config.efe.collision_weight * terms.collision,
                       visits=0, value=v, probability=p)
        for (a, t, v, terms), p in zip(moves, probs, strict=True)
    ]
    first = path[1]
    action = next((a for a, t, _, _ in moves if t == first), -1)
    steps = float(fields.goal_distance[root])
    return Plan(PlannerMode.GOAL, action, graph.place_ids[first], _top(candidates, config), waypoints,
                reason=f"goal: shortest known path, {len(path) - 1} places ({steps:.1f} steps), "
                       f"driving {len(waypoints)} waypoints to place {graph.place_ids[last]}",
                timeout_s=config.move_timeout_s * len(waypoints))


def plan_explore_path(ctx: PlanContext, config: PlannerConfig, *, root: int, cg: goal_field.ConfidentGraph,
                      fields: Fields, gain: FloatArray, time_cost: float, w_e: float) -> Plan | None:
    """Explore by the best path policy: go to the place whose view is worth most, net of the way there.

    With lidar novelty the policies that matter are "drive to place ``o`` and look": their
    expected free energy is ``-(w_e ig_o) + time_cost d(root, o)``, ``d`` the length of the
    shortest path over the transitions of ``cg`` in steps of ``graph.step_m`` (hop lengths, not
    risks: ``cg`` already leaves out the unlikely ones), which one Dijkstra evaluates for every
    place at once, however far beyond the search horizon. The plan is the first hop of the best
    policy's path, a single-sector move (the belief learns its transition; a blocked hop weakens
    it, and below ``efe.explore_probability`` cuts it, so the next decision routes around it).
    Costing each hop by its expected retries instead made the routes flap as the probabilities
    were learned (warehouse_large, 10 runs: median distance to 95 % 48.9 m against 38.8 m). The
    previous decision's target carries the commitment bonus of ``compute_fields``, so the robot
    does not flip between two similar targets. Exploration is complete when no place's gain
    exceeds ``efe.explore_stop_cost_nats`` per step of the way there (the expected free energy of
    every policy, at that rate, is no better than stopping's 0): the last scraps of unseen space
    are not worth a tour of the warehouse.
    Candidates report ``one_step_values``. A tree search from the root sees about
    ``mcts.max_depth`` steps and, measured on warehouse_large, dithered for tens of metres when
    every novelty lay beyond it.

    Args:
        ctx: Map, belief state and goal.
        config: Planner configuration.
        root: Index of the robot's place.
        cg: Transitions exploring may use (at least ``efe.explore_probability`` likely).
        fields: This decision's fields (information gain with the commitment bonus).
        gain: ``w_e ig`` by place, ``-inf`` for places below the stop bound.
        time_cost: Nats per step of the way.
        w_e: Exploration weight.

    Returns:
        The plan (a done plan when nothing is worth the way), or None when no place with gain is
        reachable (or the first hop has no action).
    """
    graph = ctx.graph
    hops = goal_field.ConfidentGraph(cg.matrix, cg.source, cg.target, np.ones(cg.source.size))
    length = goal_field.metric_graph(hops, graph.x_m, graph.y_m, step_m=graph.step_m)
    dist, pred = dijkstra(length.matrix, directed=True, indices=root, return_predecessors=True)
    reach = np.isfinite(dist) & np.isfinite(gain)
    reach[root] = False
    if not reach.any():
        return None
    stop_cost = config.efe.explore_stop_cost_nats
    if stop_cost > 0:
        worth = np.where(reach, gain - stop_cost * dist, -np.inf)
        best = int(np.argmax(worth))
        if worth[best] <= 0:
            return Plan(PlannerMode.EXPLORE, -1, -1, done=True,
                        reason=f"exploration complete: no place offers more than {stop_cost:g} nats per step "
                               f"of the way (best: place {graph.place_ids[best]}, ig "
                               f"{fields.info_gain[best]:.2f} at {dist[best]:.1f} steps)")
    score = np.where(reach, gain - time_cost * dist, -np.inf)
    target = int(np.argmax(score))
    if not np.isfinite(score[target]):
        return None
    path = [target]
    while path[-1] != root:
        path.append(int(pred[path[-1]]))
    first = path[-2]
    best_p, action = 0.0, -1
    for a in range(graph.action_count):
        row = graph.row(root, a)
        if a == graph.stay_action or row is None:
            continue
        for o, p in zip(row.outcomes, row.probabilities, strict=True):
            if o == first and p > best_p:
                best_p, action = p, a
    if action < 0:
        return None
    moves = one_step_values(graph, root, fields, w_p=0.0, w_e=w_e, config=config)
    probs = efe.softmax([v for _, _, v, _ in moves], config.mcts.precision)
    candidates = [
        CandidateTerms(action=a, target_place_id=graph.place_ids[t] if t >= 0 else -1,
                       info_gain=w_e * terms.info_gain, utility=0.0,
                       collision_cost=config.efe.collision_weight * terms.collision, visits=0, value=v,
                       probability=p)
        for (a, t, v, terms), p in zip(moves, probs, strict=True)
    ]
    return Plan(PlannerMode.EXPLORE, action, graph.place_ids[first], _top(candidates, config),
                [_pt(graph.x_m[first], graph.y_m[first])],
                reason=f"explore: best path policy, {len(path) - 1} places ({dist[target]:.1f} steps) to "
                       f"place {graph.place_ids[target]} (ig {fields.info_gain[target]:.2f}, "
                       f"value {score[target]:.2f})",
                goal_place_id=graph.place_ids[target])


def _best_target(cg: goal_field.ConfidentGraph, root: int, gain: FloatArray, cost_per_step: float) -> int:
    """The place maximising ``gain - cost_per_step * d(root, place)`` (-1 if none is reachable)."""
    if cg.size == 0:
        return -1
    d = np.asarray(dijkstra(cg.matrix, directed=True, indices=root), dtype=np.float64)
    score = np.where(np.isfinite(d), gain - cost_per_step * d, -np.inf)
    score[root] = -np.inf
    k = int(np.argmax(score))
    return k if np.isfinite(score[k]) else -1


STRATEGIES: dict[str, PlanningStrategy] = {"aif": plan_aif, "frontier": plan_frontier}
"""Planning strategies by configuration name."""


def decide(ctx: PlanContext, config: PlannerConfig) -> Plan:
    """Decide with the configured strategy.

    Raises:
        UnknownStrategy: ``config.strategy`` names no registered strategy.

    Examples:
        >>> from schemas.belief import BeliefState
    from schemas.geometry import sector_toward
        >>> from schemas.base import Pose2D
        >>> g = PlaceGraph(3)
        >>> b = BeliefState(seq=0, step=1, map_seq=0, current_place_id=0, confidence=1.0, entropy_nats=0.0,
        ...                 believed=Pose2D(x_m=0.0, y_m=0.0), localised=True, place_count=0, view_count=0)
        >>> decide(PlanContext(g, b, Goal("explore")), PlannerConfig()).action  # not in the map: STAY
        2
    """
    strategy = STRATEGIES.get(config.strategy)
    if strategy is None:
        raise UnknownStrategy(f"strategy {config.strategy!r} is not one of {sorted(STRATEGIES)}")
    return strategy(ctx, config)
