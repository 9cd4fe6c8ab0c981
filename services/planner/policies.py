"""Path policies: "drive to place o and look" evaluated for every place at once, and the moves around them.

Pure: no I/O. ``plan_explore_path`` explores by the best path policy, ``plan_known_path`` drives a
known goal along the shortest known path; ``direct_move``, ``leave_island`` and ``snap_pose_goal``
handle the places the transition graph does not lead out of or to.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse.csgraph import dijkstra

from schemas.base import Point2D
from schemas.belief import BeliefState
from schemas.geometry import sector_toward
from schemas.planner import CandidateTerms, DecisionDiagnostics, DecisionStage, PlannerMode
from services.planner import efe, goal_field
from services.planner.config import PlannerConfig
from services.planner.fields import Fields
from services.planner.graph import BLOCKED, STANDING_M, FloatArray, PlaceGraph, first_place
from services.planner.plan import Plan, PlanContext, point, top_candidates

LAST_RESORT_PROBABILITY = 1e-4
"""A goal no transition of at least ``efe.explore_probability`` leads to is routed over any this likely."""


ISLAND_EXIT_M = 2.0
"""Farthest visited place a robot whose place leads nowhere drives to directly, metres."""

ISLAND_EXIT_BEFORE_DONE_M = 6.0
"""The same while exploring, when the island is all that keeps the exploration from going on, metres.

At 2 m a generated house ended "complete" at 80 % of its ceiling: moves that stalled had left the
robot's room with BLOCKED rows only towards its door, and the nearest visited place outside was
3.7 m away (motion giving up after 2 m without progress). A goal that no transition leads to is
looked for by exploring instead; an exploration has nothing else left. The 29 suite runs with
today's motion do not change."""


def snap_pose_goal(graph: PlaceGraph, score: FloatArray, xy: tuple[float, float],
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


def leave_island(graph: PlaceGraph, belief: BeliefState, root: int, *,
                 within_m: float = ISLAND_EXIT_M) -> Plan | None:
    """A direct move to the nearest visited place no transition from ``root`` leads to (None beyond ``within_m``).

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
    if d[k] > within_m:
        return None
    target = int(others[k])
    return direct_move(graph, belief, (float(graph.x_m[target]), float(graph.y_m[target])), graph.place_ids[target],
                       stage=DecisionStage.ISLAND_EXIT,
                       reason=f"no transition leads on from place {belief.current_place_id}: a direct move to "
                              f"place {graph.place_ids[target]}, {d[k]:.2f} m away")


def direct_move(graph: PlaceGraph, belief: BeliefState, xy: tuple[float, float], target_place_id: int, *,
                stage: DecisionStage, reason: str) -> Plan:
    """A goal-mode move straight to ``xy`` as the sector action pointing there (its only candidate)."""
    sectors = graph.action_count - 1
    dx, dy = xy[0] - belief.believed.x_m, xy[1] - belief.believed.y_m
    action = sector_toward(dx, dy, sectors)
    only = CandidateTerms(action=action, target_place_id=target_place_id, info_gain=0.0, utility=0.0,
                          collision_cost=0.0, visits=0, value=0.0, probability=1.0)
    return Plan(PlannerMode.GOAL, action, target_place_id, [only], [point(*xy)], reason=reason,
                diagnostics=DecisionDiagnostics(stage=stage, goal_place_id=target_place_id,
                                                path_length_m=math.hypot(dx, dy)))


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
        out.append((a, first_place(row.outcomes), value, terms))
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
        waypoints.append(point(x, y))
        travelled += hop
        x0, y0, last = x, y, node
    if last == path[-1] and goal.believed_xy_m is not None and goal.view_id < 0:
        gx, gy = goal.believed_xy_m
        if math.hypot(gx - x0, gy - y0) > config.move_tolerance_m:
            waypoints.append(point(gx, gy))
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
    diagnostics = DecisionDiagnostics(
        stage=DecisionStage.KNOWN_PATH, goal_place_id=graph.place_ids[path[-1]], path_steps=steps,
        path_length_m=_path_length_m(graph, path), utility_nats=-w_p * steps)
    return Plan(PlannerMode.GOAL, action, graph.place_ids[first], top_candidates(candidates, config), waypoints,
                reason=f"goal: shortest known path, {len(path) - 1} places ({steps:.1f} steps), "
                       f"driving {len(waypoints)} waypoints to place {graph.place_ids[last]}",
                timeout_s=config.move_timeout_s * len(waypoints), diagnostics=diagnostics)


def _path_length_m(graph: PlaceGraph, path: list[int]) -> float:
    """Length of a path of place indices through their poses, metres."""
    idx = np.asarray(path, dtype=np.int64)
    return float(np.hypot(np.diff(graph.x_m[idx]), np.diff(graph.y_m[idx])).sum())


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
    bx, by = ctx.belief.believed.x_m, ctx.belief.believed.y_m
    n = graph.size
    # a place where the robot already stands is its place's look, not a goal: the move there would end
    # at once with nothing seen and the next decision choose it again (warehouse_mini, a picture
    # search: 340 decisions of 0 m toward a place 0.07 m away)
    here = np.zeros(reach.shape, dtype=bool)
    here[:n] = reach[:n] & (np.hypot(graph.x_m[:n] - bx, graph.y_m[:n] - by) <= STANDING_M)
    reach &= ~here
    if not reach.any():
        if here.any():
            return Plan(PlannerMode.EXPLORE, -1, -1, done=True,
                        reason=f"{'goal not found: ' if ctx.goal.kind == 'reach' else ''}exploration complete: "
                               "what is left is where the robot stands",
                        diagnostics=DecisionDiagnostics(stage=DecisionStage.EXPLORE_COMPLETE))
        return None
    stop_cost = config.efe.explore_stop_cost_nats
    if stop_cost > 0:
        worth = np.where(reach, gain - stop_cost * dist, -np.inf)
        best = int(np.argmax(worth))
        if worth[best] <= 0:
            return Plan(PlannerMode.EXPLORE, -1, -1, done=True,
                        reason=f"exploration complete: no place offers more than {stop_cost:g} nats per step "
                               f"of the way (best: place {graph.place_ids[best]}, ig "
                               f"{fields.info_gain[best]:.2f} at {dist[best]:.1f} steps)",
                        diagnostics=DecisionDiagnostics(
                            stage=DecisionStage.EXPLORE_COMPLETE, goal_place_id=graph.place_ids[best],
                            path_steps=float(dist[best]), info_gain_nats=float(gain[best]),
                            step_cost_nats=stop_cost * float(dist[best]), value_nats=float(worth[best])))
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
    if len(path) > 2 and math.hypot(graph.x_m[first] - bx, graph.y_m[first] - by) <= STANDING_M:
        # the first hop's place is where the robot already stands: that move would end at once and the
        # next decision choose it again (a generated house: 1,200 decisions of 0 m); aim at the next hop
        first = path[-3]
        action = sector_toward(graph.x_m[first] - bx, graph.y_m[first] - by, graph.action_count - 1)
    moves = one_step_values(graph, root, fields, w_p=0.0, w_e=w_e, config=config)
    probs = efe.softmax([v for _, _, v, _ in moves], config.mcts.precision)
    candidates = [
        CandidateTerms(action=a, target_place_id=graph.place_ids[t] if t >= 0 else -1,
                       info_gain=w_e * terms.info_gain, utility=0.0,
                       collision_cost=config.efe.collision_weight * terms.collision, visits=0, value=v,
                       probability=p)
        for (a, t, v, terms), p in zip(moves, probs, strict=True)
    ]
    diagnostics = DecisionDiagnostics(
        stage=DecisionStage.EXPLORE_PATH, goal_place_id=graph.place_ids[target], path_steps=float(dist[target]),
        path_length_m=_path_length_m(graph, path[::-1]), info_gain_nats=float(gain[target]),
        step_cost_nats=time_cost * float(dist[target]), value_nats=float(score[target]))
    return Plan(PlannerMode.EXPLORE, action, graph.place_ids[first], top_candidates(candidates, config),
                [point(graph.x_m[first], graph.y_m[first])],
                reason=f"explore: best path policy, {len(path) - 1} places ({dist[target]:.1f} steps) to "
                       f"place {graph.place_ids[target]} (ig {fields.info_gain[target]:.2f}, "
                       f"value {score[target]:.2f})",
                goal_place_id=graph.place_ids[target], diagnostics=diagnostics)


def best_target(cg: goal_field.ConfidentGraph, root: int, gain: FloatArray, cost_per_step: float) -> int:
    """The place maximising ``gain - cost_per_step * d(root, place)`` (-1 if none is reachable)."""
    if cg.size == 0:
        return -1
    d = np.asarray(dijkstra(cg.matrix, directed=True, indices=root), dtype=np.float64)
    score = np.where(np.isfinite(d), gain - cost_per_step * d, -np.inf)
    score[root] = -np.inf
    k = int(np.argmax(score))
    return k if np.isfinite(score[k]) else -1
