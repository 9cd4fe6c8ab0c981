"""The active-inference strategy (``strategy = "aif"``): the rules that pick how to decide, then the decision.

Pure: no bus, clock, files, logging or global RNG; the generator of a decision is
``np.random.default_rng((config.seed, belief.step))``. ``plan_aif`` goes through the stages in order
(each decision's ``diagnostics.stage`` says which one decided): re-localise while not localised;
stop at the goal; approach a known goal along the shortest known path (``policies``); explore by
path policies while the lidar estimates novelty (``policies``); else the expected-free-energy tree
search (``mcts``) with the value fields beyond its horizon (``fields``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from schemas.base import Point2D
from schemas.belief import BeliefState
from schemas.planner import CandidateTerms, DecisionDiagnostics, DecisionStage, PlannerMode
from services.planner import efe, goal_field, picture, team
from services.planner.config import PlannerConfig
from services.planner.efe import UNKNOWN, choose_action
from services.planner.fields import Fields, compute_fields, goal_scores
from services.planner.graph import BLOCKED, FloatArray, PlaceGraph
from services.planner.mcts import SearchParams, SearchProblem, search
from services.planner.plan import Plan, PlanContext, point, top_candidates
from services.planner.policies import (
    ISLAND_EXIT_BEFORE_DONE_M,
    LAST_RESORT_PROBABILITY,
    best_target,
    direct_move,
    leave_island,
    plan_explore_path,
    plan_known_path,
    snap_pose_goal,
)
from services.planner.relocalise import nearly_localised, plan_relocalise


def stay_plan(belief: BeliefState, mode: PlannerMode, stay: int, reason: str, stage: DecisionStage) -> Plan:
    """Stay where the robot is (and look again)."""
    return Plan(mode, stay, belief.current_place_id, waypoints=[point(belief.believed.x_m, belief.believed.y_m)],
                reason=reason, diagnostics=DecisionDiagnostics(stage=stage))


def move_waypoint(graph: PlaceGraph, belief: BeliefState, action: int, target: int) -> Point2D:
    """Where a one-sector move goes: its target place, else one step along the sector."""
    if target >= 0:
        return point(graph.x_m[target], graph.y_m[target])
    x, y = graph.sector_point(belief.believed.x_m, belief.believed.y_m, action)
    return point(x, y)


@dataclass(frozen=True, slots=True)
class Route:
    """How the tree search values the map for this decision (the output of the goal or explore stage).

    Attributes:
        mode: GOAL or EXPLORE.
        cg: The transitions the fields were computed over.
        fields: The value fields.
        w_e: Exploration weight.
        w_p: Preference weight (0 exploring).
        time_cost: Nats per step while exploring (0 for goals).
        goal_place: Best target exploring with lidar novelty (-1 if none): reported, and committed to.
    """

    mode: PlannerMode
    cg: goal_field.ConfidentGraph
    fields: Fields
    w_e: float
    w_p: float
    time_cost: float
    goal_place: int = -1


def plan_aif(ctx: PlanContext, config: PlannerConfig) -> Plan:
    """Decide by expected free energy on the belief's map, stage by stage.

    Stages, in order (``Plan.diagnostics.stage``): NOT_IN_MAP (stay and look); RELOCALISE while not
    localised; GOAL_REACHED / GOAL_PROBE (a picture goal's look closer) / GOAL_POSE at the goal;
    ISLAND_EXIT when no transition leads on; KNOWN_PATH toward a known goal (exploration weight
    ``goal_exploration_weight``, 0 by default); EXPLORE_COMPLETE when no reachable place offers
    information gain above the bound; EXPLORE_PATH while the lidar estimates novelty; else
    TREE_SEARCH.

    Args:
        ctx: Map, belief state and goal.
        config: Planner configuration.

    Returns:
        The plan (action, target, per-candidate terms, waypoints, diagnostics), or a done plan.
    """
    graph, belief, goal = ctx.graph, ctx.belief, ctx.goal
    rng = np.random.default_rng((config.seed, belief.step))
    if not graph.has_place(belief.current_place_id):
        return stay_plan(belief, PlannerMode.EXPLORE, graph.stay_action,
                         f"place {belief.current_place_id} is not in the map yet: stay and look",
                         DecisionStage.NOT_IN_MAP)
    if not belief.localised and config.relocalise.enabled and not nearly_localised(graph, belief, config):
        plan = plan_relocalise(ctx, config, rng)
        if plan is not None:
            return plan
    root = graph.index_of(belief.current_place_id)
    score = goal_scores(graph, goal, config)
    outcome = _at_goal(ctx, config, root=root, score=score)
    if isinstance(outcome, Plan):
        return outcome
    score = outcome
    route: Route | Plan | None = None
    if goal.kind == "reach" and bool(np.any(score >= config.efe.goal_reached_score)):
        route = _route_to_goal(ctx, config, root=root, score=score)
    if route is None:
        route = _explore(ctx, config, root=root, score=score)
    if isinstance(route, Plan):
        return route
    return _tree_decision(ctx, config, root=root, route=route, rng=rng)


def _at_goal(ctx: PlanContext, config: PlannerConfig, *, root: int, score: FloatArray) -> Plan | FloatArray:
    """GOAL_REACHED, GOAL_PROBE and GOAL_POSE: a plan at the goal, else the goal scores to plan with.

    A pose goal with no place close enough to score as the goal gets a stand-in place
    (``policies.snap_pose_goal``); at the stand-in, the robot drives to the pose itself.
    """
    graph, belief, goal = ctx.graph, ctx.belief, ctx.goal
    cfg = config.efe
    if goal.kind == "reach" and goal.picture is not None:
        seen = goal.picture
        if seen.accepted_place_id == belief.current_place_id and seen.accepted_step == belief.step and \
                belief.localised:
            return Plan(PlannerMode.GOAL, -1, belief.current_place_id, done=True,
                        reason=f"goal reached at place {belief.current_place_id}: the fresh look matches the picture "
                               f"(p {seen.here_probability:.2f}, posterior {seen.posterior:.2f})",
                        diagnostics=DecisionDiagnostics(stage=DecisionStage.GOAL_REACHED, path_steps=0.0))
        probe = seen.probe
        if probe is not None and probe.target is not None and belief.localised:
            return probe_move(belief, probe, tolerance_m=config.move_tolerance_m)
        return score
    known = goal.kind == "reach" and bool(np.any(score >= cfg.goal_reached_score))
    if known and score[root] >= cfg.goal_reached_score and belief.localised:
        return Plan(PlannerMode.GOAL, -1, belief.current_place_id, done=True,
                    reason=f"goal reached at place {belief.current_place_id} (score {score[root]:.2f})",
                    diagnostics=DecisionDiagnostics(stage=DecisionStage.GOAL_REACHED, path_steps=0.0))
    if goal.kind != "reach" or known or goal.view_id >= 0 or goal.believed_xy_m is None:
        return score
    score = snap_pose_goal(graph, score, goal.believed_xy_m, config)
    if score[root] < cfg.goal_reached_score:
        return score
    gx, gy = goal.believed_xy_m
    gap = math.hypot(gx - belief.believed.x_m, gy - belief.believed.y_m)
    if gap <= cfg.goal_pose_sigma_m * math.sqrt(2.0 * math.log(2.0)):
        return Plan(PlannerMode.GOAL, -1, belief.current_place_id, done=True,
                    reason=f"goal reached: {gap:.2f} m from the goal pose",
                    diagnostics=DecisionDiagnostics(stage=DecisionStage.GOAL_REACHED, path_length_m=gap))
    return direct_move(graph, belief, (gx, gy), belief.current_place_id, stage=DecisionStage.GOAL_POSE,
                       reason=f"goal: from place {belief.current_place_id}, the nearest to the goal pose, "
                              f"{gap:.2f} m to the pose")


PROBE_ACTION = -1


def probe_move(belief: BeliefState, probe: picture.Probe, *, tolerance_m: float) -> Plan:
    """GOAL_PROBE: drive to the next look of a picture goal's local search (no action: no transition to learn).

    The waypoint lies ``tolerance_m`` beyond the look's point on the line from the robot: a move
    ends as soon as the robot is within its tolerance, so the robot stops about at the point.
    """
    assert probe.target is not None
    x, y = probe.target
    gap = math.hypot(x - belief.believed.x_m, y - belief.believed.y_m)
    if gap > 1e-6:
        x += (x - belief.believed.x_m) * tolerance_m / gap
        y += (y - belief.believed.y_m) * tolerance_m / gap
    return Plan(PlannerMode.GOAL, PROBE_ACTION, belief.current_place_id, waypoints=[point(x, y)],
                reason=f"goal picture: look closer, {gap:.2f} m from here (best score {probe.best_score:.2f}, "
                       f"{probe.left} looks left)",
                diagnostics=DecisionDiagnostics(stage=DecisionStage.GOAL_PROBE, goal_place_id=belief.current_place_id,
                                                path_length_m=gap))


def _route_to_goal(ctx: PlanContext, config: PlannerConfig, *, root: int, score: FloatArray) -> Route | Plan | None:
    """ISLAND_EXIT and KNOWN_PATH: the way to a goal the map knows (None when there is none: explore).

    No confident way there: the doubtful transitions exploration uses are tried, then any (a robot
    boxed in by BLOCKED counts tries its least blocked move); a place no transition leads out of
    is left by a direct move.
    """
    graph, belief, goal = ctx.graph, ctx.belief, ctx.goal
    cfg = config.efe
    w_p = goal.preference_weight if goal.preference_weight is not None else cfg.preference_weight
    w_e = goal.exploration_weight if goal.exploration_weight is not None else cfg.goal_exploration_weight
    cg = goal_field.confident_graph(graph, min_probability=cfg.confident_probability)
    fields = compute_fields(graph, cg, score, w_e=w_e, w_p=w_p, time_cost=0.0, config=config)
    for floor in (cfg.explore_probability, LAST_RESORT_PROBABILITY):
        if np.isfinite(fields.goal_distance[root]):
            break
        loose = goal_field.confident_graph(graph, min_probability=floor)
        loose_fields = compute_fields(graph, loose, score, w_e=w_e, w_p=w_p, time_cost=0.0, config=config)
        if np.isfinite(loose_fields.goal_distance[root]):
            cg, fields = loose, loose_fields
    if not np.isfinite(fields.goal_distance[root]):
        return leave_island(graph, belief, root)
    if w_e == 0 and belief.localised:
        plan = plan_known_path(ctx, config, root=root, cg=cg, fields=fields, w_p=w_p)
        if plan is not None:
            return plan
    return Route(PlannerMode.GOAL, cg, fields, w_e=w_e, w_p=w_p, time_cost=0.0)


def _explore(ctx: PlanContext, config: PlannerConfig, *, root: int, score: FloatArray) -> Route | Plan:
    """EXPLORE_COMPLETE and EXPLORE_PATH: explore (information gain and a step cost), or stop."""
    graph, goal = ctx.graph, ctx.goal
    cfg = config.efe
    explore_w = goal.exploration_weight if goal.exploration_weight is not None else cfg.exploration_weight
    w_e = explore_w if explore_w > 0 else 1.0
    time_cost = cfg.explore_step_cost_nats
    lidar = efe.novelty_known(graph)
    bound = cfg.min_novelty_gain_nats if lidar else cfg.min_info_gain_nats
    bonus = picture.search_bonus(graph, goal.picture, config.picture) if goal.picture is not None else None
    if lidar and time_cost > 0:
        cg = goal_field.confident_graph(graph, min_probability=cfg.explore_probability,
                                        risk_steps=cfg.collision_weight / time_cost)
    else:
        cg = goal_field.confident_graph(graph, min_probability=cfg.confident_probability)
    commit = -1
    if lidar and graph.has_place(ctx.previous_goal_place_id):
        commit = graph.index_of(ctx.previous_goal_place_id)

    def explore_fields(cg: goal_field.ConfidentGraph) -> Fields:
        out = compute_fields(graph, cg, score, w_e=w_e, w_p=0.0, time_cost=time_cost, config=config,
                             nonadditive=lidar, commit=commit)
        if bonus is not None and bonus.any():  # the preference over observations: look where the goal may be seen
            out = replace(out, info_gain=out.info_gain + bonus)
        return out

    fields = explore_fields(cg)
    reachable = goal_field.reachable_from(cg, root)
    best = float(fields.info_gain[reachable].max()) if reachable.size else 0.0
    if best < bound and lidar and time_cost > 0 and float(fields.info_gain.max(initial=0.0)) >= bound:
        # what is left lies only beyond doubtful transitions (failed moves made them unlikely, not
        # impossible; measured on a generated office: "complete" at 96 % of the ceiling with rooms
        # unseen 2 m away): explore through them, as a goal is approached, before anything else
        loose = goal_field.confident_graph(graph, min_probability=LAST_RESORT_PROBABILITY,
                                           risk_steps=cfg.collision_weight / time_cost)
        loose_reach = goal_field.reachable_from(loose, root)
        if loose_reach.size and float(fields.info_gain[loose_reach].max()) >= bound:
            cg, reachable, fields = loose, loose_reach, explore_fields(loose)
            best = float(fields.info_gain[reachable].max())
    if best < bound and float(fields.info_gain.max(initial=0.0)) >= bound:
        # something is left, but no transition from here leads to it (the robot's place is an island:
        # measured on a generated house, the run ended at 80 % with rooms unseen): drive to the
        # nearest visited place the island does not reach, and decide again from there
        exit_plan = leave_island(graph, ctx.belief, root, within_m=ISLAND_EXIT_BEFORE_DONE_M)
        if exit_plan is not None:
            return exit_plan
    if best < bound:
        what = "goal not found: " if goal.kind == "reach" else ""
        return Plan(PlannerMode.EXPLORE, -1, -1, done=True,
                    reason=f"{what}exploration complete: no reachable place offers information gain "
                           f"above {bound:g} nats (best {best:.3f})",
                    diagnostics=DecisionDiagnostics(stage=DecisionStage.EXPLORE_COMPLETE, info_gain_nats=w_e * best))
    goal_place = -1
    if lidar:
        gain = np.where(fields.info_gain >= bound, w_e * fields.info_gain, -np.inf)
        if config.efe.explore_by_path:
            plan = _team_explore_path(ctx, config, root=root, cg=cg, fields=fields, gain=gain,
                                      time_cost=time_cost, w_e=w_e)
            if plan is None:
                plan = plan_explore_path(ctx, config, root=root, cg=cg, fields=fields, gain=gain,
                                         time_cost=time_cost, w_e=w_e)
            if plan is not None:
                return plan
        goal_place = best_target(cg, root, gain, time_cost)
    return Route(PlannerMode.EXPLORE, cg, fields, w_e=w_e, w_p=0.0, time_cost=time_cost, goal_place=goal_place)


def _team_explore_path(ctx: PlanContext, config: PlannerConfig, *, root: int, cg: goal_field.ConfidentGraph,
                       fields: Fields, gain: FloatArray, time_cost: float, w_e: float) -> Plan | None:
    """A fleet's path policy: the other robots' claims discounted (``services.planner.team``).

    What another robot has seen (its trail) is discounted for the choice and the stop rule; what it
    is about to see (its target) for the choice only: when that leaves nothing worth the way, the
    choice is made without it. None (the undiscounted choice decides) alone or when nothing is claimed.
    """
    cfg = config.team
    if ctx.team is None or ctx.team.empty or cfg.novelty_discount <= 0:
        return None
    about, seen = team.claimed(ctx.graph, ctx.team, target_radius_m=cfg.target_radius_m,
                               trail_radius_m=cfg.trail_radius_m)
    if not about.any() and not seen.any():
        return None
    left = team.discounted(gain, seen, cfg.novelty_discount)

    def choose(g: FloatArray) -> Plan | None:
        return plan_explore_path(ctx, config, root=root, cg=cg, fields=fields, gain=g, time_cost=time_cost, w_e=w_e)

    plan = choose(team.discounted(left, about, cfg.novelty_discount)) if about.any() else None
    if plan is None or plan.done:
        plan = choose(left)
    return plan


def _tree_decision(ctx: PlanContext, config: PlannerConfig, *, root: int, route: Route,
                   rng: np.random.Generator) -> Plan:
    """TREE_SEARCH: the expected-free-energy tree search from ``root``, the fields valuing its frontier."""
    graph, belief = ctx.graph, ctx.belief
    cfg = config.efe
    fields, mode, w_e, goal_place = route.fields, route.mode, route.w_e, route.goal_place
    gamma = config.mcts.discount
    if route.w_p > 0:
        ln_c, pref = efe.log_preference(fields.goal_score), route.w_p
    else:
        ln_c, pref = np.full(graph.size, -1.0), route.time_cost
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
        k, probs = choose_action(values, config, rng)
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
    goal_steps = float(fields.goal_distance[root])
    if mode is PlannerMode.GOAL and math.isfinite(goal_steps):
        reason += f", goal {goal_steps:.1f} steps away"
    if goal_place >= 0:
        reason += f", heading for place {graph.place_ids[goal_place]} (ig {fields.info_gain[goal_place]:.2f})"
    chosen_terms = candidates[k]
    diagnostics = DecisionDiagnostics(
        stage=DecisionStage.TREE_SEARCH, goal_place_id=graph.place_ids[goal_place] if goal_place >= 0 else -1,
        path_steps=goal_steps if mode is PlannerMode.GOAL and math.isfinite(goal_steps) else None,
        info_gain_nats=chosen_terms.info_gain, utility_nats=chosen_terms.utility,
        collision_cost_nats=chosen_terms.collision_cost, step_cost_nats=route.time_cost or None,
        value_nats=chosen.value, tree_depth=result.depth_reached, simulations=result.simulations)
    return Plan(mode, chosen.action, graph.place_ids[target] if target >= 0 else -1,
                top_candidates(candidates, config), [move_waypoint(graph, belief, chosen.action, target)],
                reason=reason, goal_place_id=graph.place_ids[goal_place] if goal_place >= 0 else -1,
                diagnostics=diagnostics)
