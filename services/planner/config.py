"""Configuration of the planner service (one pydantic model, nested per strategy).

The defaults follow the paper (de Tinguy et al., ICCAS 2025): preference weight 5, exploration
weight 0 in goal runs, a look-ahead of about 14 m (``mcts.max_depth`` 22 steps of 0.65 m).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.robot import RobotBody, share_body


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class EfeConfig(_Section):
    """Weights and bounds of the expected-free-energy terms (all in nats unless named otherwise).

    Attributes:
        exploration_weight: Weight of information gain in explore missions.
        goal_exploration_weight: Weight of information gain in reach missions with a known goal
            (0, as the paper: "the exploration term was set to 0").
        preference_weight: Weight of the log preference for the goal (paper: 5).
        collision_weight: Cost of a predicted collision, times P(BLOCKED).
        view_novelty_nats: Expected visual information gain of a never-visited place.
        revisit_fraction: Share of ``view_novelty_nats`` a visited place keeps, times
            ``1 - view_confidence`` (a visited place whose view is uncertain still teaches a little).
        transition_info_weight: Weight of the entropy of a transition row (where will I be).
        unknown_block_probability: P(BLOCKED) assumed for a (place, action) without a row.
        unknown_info_gain_nats: Information gain assumed for a (place, action) without a row.
        explore_step_cost_nats: Cost of every step while exploring (a preference for learning soon,
            reported as the utility term); it keeps a far novelty pulling through collision risks.
        min_info_gain_nats: Stop rule: exploration is complete when no reachable place offers more.
        confident_probability: Transitions at least this likely form the goal/exploration fields
            and the reachability of the stop rule.
        goal_pose_sigma_m: Width of the preference around a goal pose.
        goal_pose_snap_m: A goal pose with no place within the reach of its preference is led to
            through the nearest visited place this close to it.
        goal_reached_score: A place whose goal score reaches this is "the goal".
        novelty_nats_per_m2: Information gain per m² of expected novelty (unknown area the lidar
            would see from a place, ``PlaceInfo.novelty_m2``).
        novelty_view_nats: Information gain of the new view of an unvisited place when its expected
            novelty is known (below ``min_info_gain_nats``: views alone do not keep exploring).
        novelty_commit_nats: Extra information gain credited to the previous decision's goal place
            while it still offers more than ``min_novelty_gain_nats`` (hysteresis: a greedy
            next-best-view otherwise flips between two similar targets and travels twice).
        min_novelty_gain_nats: Stop rule when novelty is known: exploration is complete when no
            reachable place offers more; places offering less are not targets either.
        explore_probability: When novelty is known, transitions at least this likely form the
            exploration field and the reachability of the stop rule (lower than
            ``confident_probability``: a doubtful edge is costed by its risk, not cut).
        explore_by_path: When novelty is known, choose among the path policies to every place
            (``core.plan_explore_path``); False: the tree search chooses the move.
        explore_stop_cost_nats: With ``explore_by_path``, exploration is complete when no place
            offers more information gain than this per step of the way there (0: only when none
            offers more than ``min_novelty_gain_nats``).
    """

    exploration_weight: float = Field(default=1.0, ge=0)
    goal_exploration_weight: float = Field(default=0.0, ge=0)
    preference_weight: float = Field(default=5.0, ge=0)
    collision_weight: float = Field(default=3.0, ge=0)
    view_novelty_nats: float = Field(default=1.0, gt=0)
    revisit_fraction: float = Field(default=0.1, ge=0, le=1)
    transition_info_weight: float = Field(default=0.2, ge=0)
    unknown_block_probability: float = Field(default=0.5, ge=0, le=1)
    unknown_info_gain_nats: float = Field(default=0.0, ge=0)
    explore_step_cost_nats: float = Field(default=0.7, ge=0)
    min_info_gain_nats: float = Field(default=0.2, ge=0)
    confident_probability: float = Field(default=0.2, gt=0, le=1)
    goal_pose_sigma_m: float = Field(default=0.5, gt=0)
    goal_pose_snap_m: float = Field(default=1.5, ge=0)
    goal_reached_score: float = Field(default=0.5, gt=0, le=1)
    novelty_nats_per_m2: float = Field(default=0.2, ge=0)
    novelty_view_nats: float = Field(default=0.02, ge=0)
    novelty_commit_nats: float = Field(default=1.5, ge=0)
    min_novelty_gain_nats: float = Field(default=0.1, ge=0)
    explore_probability: float = Field(default=0.05, gt=0, le=1)
    explore_by_path: bool = True
    explore_stop_cost_nats: float = Field(default=0.2, ge=0)


class MctsConfig(_Section):
    """Monte Carlo tree search (UCT) parameters.

    Attributes:
        num_simulations: Simulations per decision (one new node each). With look-ahead priors the
            best branch deepens by about one step per simulation where one route dominates (a
            corridor, a goal), up to ``max_depth``; in open lattices the tree is wider (mean depth
            about 6 at 1,000 places, see ``benchmarks/planner.py``); the fields value the rest.
        max_depth: Depth limit in steps; 22 x 0.65 m = 14.3 m, the paper's horizon.
        discount: Per-step discount of future terms.
        exploration_constant: UCT constant c, in units of ``value_scale`` (the largest weight).
        precision: Softmax precision over root values (1/nats) for the action choice.
        sample_action: Sample the action from the softmax (True) or take its argmax.
    """

    num_simulations: int = Field(default=128, ge=1, le=100_000)
    max_depth: int = Field(default=22, ge=1, le=500)
    discount: float = Field(default=0.99, gt=0, le=1)
    exploration_constant: float = Field(default=0.2, ge=0)
    precision: float = Field(default=8.0, ge=0)
    sample_action: bool = True


class RelocaliseConfig(_Section):
    """Re-localisation (``BeliefState.localised`` false).

    Attributes:
        enabled: Choose disambiguating actions while not localised (else plan from the MAP place).
        min_gain_nats: Below this expected entropy reduction, fall back to ordinary planning.
        local_radius_m: Top places this close to the likeliest one are one hypothesis.
        local_mass: No re-localisation while that hypothesis holds this share of the posterior.
    """

    enabled: bool = True
    min_gain_nats: float = Field(default=0.01, ge=0)
    local_radius_m: float = Field(default=1.0, ge=0)
    local_mass: float = Field(default=0.8, gt=0, le=1)


class PictureConfig(_Section):
    """A goal given as a picture (``picture``).

    Attributes:
        accept_probability: The goal is reached where a fresh look makes its hypothesis at least
            this likely (against every other and "nowhere seen").
        reject_probability: A goal place whose fresh look is less likely than this is dropped.
        distinct_m: Candidate places closer than this are one hypothesis.
        min_candidate_probability: Candidates below this are ignored.
        approach_odds_share: Hypotheses with at least this share of the best one's odds are driven to.
        search_nats: Information gain added, times the probability that the goal is seen from
            there, to unvisited places while exploring for the goal (``picture.search_bonus``): the
            goal's preference, ``efe.preference_weight`` times the 1-nat span of lnC.
        search_min_posterior: Hypotheses less likely than this draw no search.
        refine_probability: A fresh look at least this likely (not accepted) starts a local search
            for the picture's spot (``picture.Probe``: look closer).
        refine_looks: Looks a local search takes at most (0: no local search).
        refine_step_m: A look of a local search farther than half this from the point it aimed
            at marks the point unreachable; the search's samples are the places' looks within
            five times this of where it started.
        refine_radius_m: No local search starts this close to where one ended.
        refine_max_m: A local search's next look is at most this far from its best look.
        spot_search_m: The spot of a local search is looked for within this of where it started.
        spot_rise: Score of a look at the spot above that of a look that does not show it
            (``picture.spot_estimate``; warehouse_mini, a panorama: 0.87 against 0.17).
        spot_decay_m: Distance over which that rise falls by 1/e (0.18 m: the same measurement).
    """

    accept_probability: float = Field(default=0.8, gt=0, le=1)
    reject_probability: float = Field(default=0.2, ge=0, le=1)
    distinct_m: float = Field(default=2.0, gt=0)
    min_candidate_probability: float = Field(default=0.05, ge=0, le=1)
    approach_odds_share: float = Field(default=0.5, gt=0, le=1)
    search_nats: float = Field(default=5.0, ge=0)
    search_min_posterior: float = Field(default=0.1, ge=0, le=1)
    refine_probability: float = Field(default=0.45, ge=0, le=1)
    refine_looks: int = Field(default=10, ge=0, le=100)
    refine_step_m: float = Field(default=0.3, gt=0.05, le=2.0)
    refine_radius_m: float = Field(default=1.0, ge=0)
    refine_max_m: float = Field(default=0.6, gt=0)
    spot_search_m: float = Field(default=1.2, gt=0, le=5)
    spot_rise: float = Field(default=0.7, gt=0, le=1)
    spot_decay_m: float = Field(default=0.18, gt=0.01, le=5)


class FrontierConfig(_Section):
    """Frontier-exploration baseline (explore_lite-like) on a lidar occupancy grid.

    Attributes:
        resolution_m: Cell size.
        extent_m: Side of the square grid at first, centred on the first odometry pose.
        grow_m: The grid grows by at least this on a side a scan could reach beyond (no building is too big).
        planning_resolution_m: Cell size of the planning grid (blocks of mapping cells) on which
            paths are searched, obstacles inflated by ``body.radius_m``.
        body: The robot (``schemas.robot``): obstacles are inflated by its radius for path search.
        clearance_m: Paths pay extra within this distance of obstacles (a costmap's inflation decay).
        clearance_weight: Extra cost per metre at the inscribed radius (0 at ``clearance_m``).
        approach_m: A frontier counts as reachable when a reachable planning cell lies this close to
            it (the robot looks past it from there, e.g. into a gap too narrow to enter).
        hit_log_odds: Log-odds added to the cell a beam ends in.
        miss_log_odds: Log-odds added (negative) to the cells a beam crosses.
        clamp_log_odds: Log-odds are clamped to +-this.
        occupied_log_odds: A cell above this is occupied.
        free_log_odds: A cell below this is free.
        max_range_m: Beams are used up to this range.
        min_frontier_size_m: Smaller frontier clusters are ignored (cells x resolution; explore_lite's
            ``min_frontier_size`` default). Exploration is done when no larger one is reachable.
        distance_weight: explore_lite ``potential_scale``: cost per metre of distance.
        size_weight: explore_lite ``gain_scale``: reward per metre of frontier size.
        blacklist_radius_m: A frontier within this of a failed target is skipped.
        waypoint_spacing_m: Spacing of the waypoints sent along the A* path.
        move_timeout_s: ``MoveTo.timeout_s`` of a frontier goal.
        max_path_m: Longest path sent in one MoveTo (the rest comes at the next step).
    """

    resolution_m: float = Field(default=0.05, gt=0)
    extent_m: float = Field(default=60.0, gt=1)
    grow_m: float = Field(default=10.0, gt=0)
    planning_resolution_m: float = Field(default=0.1, gt=0)
    body: RobotBody = Field(default_factory=RobotBody)
    clearance_m: float = Field(default=0.6, ge=0)
    clearance_weight: float = Field(default=3.0, ge=0)
    approach_m: float = Field(default=0.6, ge=0)
    hit_log_odds: float = Field(default=0.85, gt=0)
    miss_log_odds: float = Field(default=0.4, gt=0)
    clamp_log_odds: float = Field(default=4.0, gt=0)
    occupied_log_odds: float = Field(default=0.7)
    free_log_odds: float = Field(default=-0.2)
    max_range_m: float = Field(default=12.0, gt=0)
    min_frontier_size_m: float = Field(default=0.75, ge=0)
    distance_weight: float = Field(default=3.0, ge=0)
    size_weight: float = Field(default=1.0, ge=0)
    blacklist_radius_m: float = Field(default=0.4, ge=0)
    waypoint_spacing_m: float = Field(default=0.3, gt=0)
    move_timeout_s: float = Field(default=60.0, gt=0)
    max_path_m: float = Field(default=3.0, gt=0)


class TeamConfig(_Section):
    """A fleet: this robot explores with others (``services.planner.team``).

    Attributes:
        enabled: Publish an ``Intent`` with every decision and hear the other robots' (off: one robot).
        origin: This robot's start pose ``[x_m, y_m, yaw_rad]`` in the team's common frame (where its
            believed frame begins).
        novelty_discount: Share of a claimed place's information gain taken away (1: counted as seen;
            0: the robots ignore each other).
        target_radius_m: Places this close to another robot's current target are claimed.
        trail_radius_m: Places this close to where another robot has been are claimed.
    """

    enabled: bool = False
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    novelty_discount: float = Field(default=1.0, ge=0, le=1)
    target_radius_m: float = Field(default=3.0, ge=0, le=100)
    trail_radius_m: float = Field(default=2.0, ge=0, le=100)


class PlannerConfig(_Section):
    """The planner service configuration.

    Attributes:
        strategy: ``"aif"`` (expected free energy + MCTS) or ``"frontier"`` (baseline).
        seed: Seed of the per-step generator ``np.random.default_rng((seed, step))``.
        body: The robot's size and action model (``schemas.robot``; its step is replaced by the
            snapshot's); copied into ``frontier``.
        move_tolerance_m: ``MoveTo.tolerance_m``.
        move_timeout_s: ``MoveTo.timeout_s`` of a one-step move.
        view_query_timeout_s: Timeout of the perception query for a goal given as an image. A fault
            timer: a reply missed changes the decision, so it is long enough that only a perception
            that is down misses it (a loaded machine answers in well under a second).
        snapshot_timeout_s: Timeout of the belief query for a map snapshot (a fault timer too).
        max_candidates: Candidates reported per decision (the best by value).
        goal_path_max_m: Longest stretch of the shortest known path to a known goal sent in one
            ``MoveTo``, metres (at least one place; the rest after the next observation).
        step_window: A ``BeliefState`` whose step is more than this beyond the last one decided on is
            refused (counted in ``Health.rejected``); a new mission re-reads the belief's step.
        max_skipped_states: States skipped in a row because they do not answer the move in flight,
            after which the planner decides anyway (a lost move result must not stall the loop).
        state_dir: Where the next goal id is kept (``goals.json``), so a restarted planner never reuses
            one (motion and perception skip a goal id they handled); None: the belief's step is the floor.
        efe: Expected-free-energy terms.
        mcts: Tree search.
        relocalise: Re-localisation mode.
        picture: Goals given as a picture.
        frontier: Frontier baseline.
        team: Exploring with other robots (a fleet).
    """

    strategy: Literal["aif", "frontier"] = "aif"
    seed: int = Field(default=0, ge=0)
    body: RobotBody = Field(default_factory=RobotBody)
    move_tolerance_m: float = Field(default=0.15, gt=0, le=5)
    move_timeout_s: float = Field(default=60.0, gt=0, le=3600)
    view_query_timeout_s: float = Field(default=10.0, gt=0)
    snapshot_timeout_s: float = Field(default=10.0, gt=0)
    max_candidates: int = Field(default=64, ge=1, le=64)
    goal_path_max_m: float = Field(default=1.5, gt=0)
    step_window: int = Field(default=10_000, ge=1)
    max_skipped_states: int = Field(default=5, ge=1)
    state_dir: str | None = None
    efe: EfeConfig = EfeConfig()
    mcts: MctsConfig = MctsConfig()
    relocalise: RelocaliseConfig = RelocaliseConfig()
    picture: PictureConfig = PictureConfig()
    frontier: FrontierConfig = FrontierConfig()
    team: TeamConfig = TeamConfig()

    @model_validator(mode="before")
    @classmethod
    def _share_body(cls, data: Any) -> Any:
        return share_body(data, "frontier")


CONFIG_MODEL = PlannerConfig
"""The model of this service's whole configuration (``runtime.compose.service_config_model`` finds it)."""
