"""Configuration of the belief service (pydantic, frozen, validated at the edge).

``BeliefConfig`` holds the model's parameters and is all the pure core sees. ``BeliefServiceConfig``
adds what only the adapter needs (the checkpoint directory). The learning-rate table defaults to the
paper's (de Tinguy et al. 2025, Table 1); ``learning = "reference"`` selects the authors' code values.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from schemas.robot import RobotBody


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class LearningRates(_Model):
    """Signed Dirichlet learning rates (pseudo-counts per update) of the transition rows.

    "Forward" is the row of the action taken (from -> to), "reverse" the row of the reverse action
    (to -> from). Positive rates add evidence for the transition; negative ones remove it (never
    below zero) and add the same amount to the row's BLOCKED outcome.
    """

    experienced_forward: float = Field(default=7.0, ge=0)
    experienced_reverse: float = Field(default=5.0, ge=0)
    failed_forward: float = Field(default=-7.0, le=0)
    failed_reverse: float = Field(default=-5.0, le=0)
    predicted_forward: float = Field(default=5.0, ge=0)
    predicted_reverse: float = Field(default=3.0, ge=0)
    predicted_blocked_forward: float = Field(default=-5.0, le=0)
    predicted_blocked_reverse: float = Field(default=-3.0, le=0)


LEARNING_PRESETS: dict[str, LearningRates] = {
    "paper": LearningRates(),
    "reference": LearningRates(experienced_forward=10.0, experienced_reverse=7.0,
                               failed_forward=-10.0, failed_reverse=-7.0),
}
"""Named learning-rate tables: the paper's Table 1 and the authors' code (``V5.update_B`` callers)."""


class BeliefConfig(_Model):
    """Parameters of the belief model. Distances in metres, angles in radians.

    Attributes:
        body: The robot's radius (half-width of the corridor a move needs), step length and sector
            count (actions 0..n-1 plus STAY = n): ``schemas.robot.RobotBody``, shared by every service.
        influence_radius_m: Minimum distance between two places.
        sector_reach_m: An existing place closer than this in a sector is that action's target.
        expansion_depth: Hypothetical places per free sector (chain length along the sector).
        max_targets: Place outcomes kept per (place, action) row, besides BLOCKED.
        count_cap: A row whose total count exceeds this is scaled down to it (keeps it adaptable).
        learning: Learning-rate table, or the name of a preset (``"paper"``, ``"reference"``).
        apply_b_factor: Multiply transition updates by the current B (the paper's Eq. 2 literally).
        view_learning_rate: Pseudo-count added to a place's view counts per visit (A_o learning).
        view_prior: Symmetric Dirichlet prior of every place's view distribution.
        pose_sigma_m: Standard deviation of the motion kernel for a zero displacement.
        odometry_noise_fraction: Extra standard deviation per metre of measured displacement.
        max_search_radius_m: Largest radius of the candidate search around a predicted pose (three
            sigmas, growing with the displacement), so one absurd displacement cannot make a step endless.
        pose_outlier: Floor of the motion kernel (relative to its peak): how possible a teleport is.
        transition_weight: Exponent of the learned transition prior (odometry must be able to win).
        transition_prior: Dirichlet concentration c0 of the "any other place" outcome of every row.
        min_transition_mix: Lower bound of that outcome's share of a row.
        lost_threshold: A localised belief is lost when the posterior mass within
            ``localised_radius_m`` of the most probable place falls below this.
        relocalised_threshold: A lost belief is localised again when that mass reaches this.
        localised_radius_m: Places this close to the most probable one are one hypothesis of where
            the robot is: a robot between two places 0.5 m apart splits the posterior between them
            and still knows where it is.
        view_conflict_ratio: A known view explained this many times better by a place beyond the
            influence radius than by the inferred place means "lost" (0 disables).
        pose_pull_gain: Share of the gap to the inferred place's pose closed per confident step.
        failure_statuses: Move statuses that count as an experienced failed transition.
        max_support: Places kept in the sparse posterior.
        min_probability: Posterior entries below this are dropped.
        view_candidates: Places recalled per observed view id (from the view index).
        learn_min_probability: Posterior entries below this are not learned from.
        visibility_enabled: Keep the lidar visibility grid and estimate each place's novelty.
        visibility_cell_m: Cell side of the visibility grid.
        visibility_extent_m: Side of the square grid at first, centred on the first believed pose; a
            sweep that reaches beyond it grows it by what it needs plus a quarter of this (32 m: at
            0.05 m cells a 100 m grid was 4 M cells, and every whole-grid pass cost milliseconds).
        novelty_range_m: Range of the novelty ray casting (at most the lidar's range).
        novelty_rays: Rays of the novelty ray casting (over 360 degrees).
        novelty_step_m: Radial sample spacing of the ray casting.
        novelty_budget: Places whose novelty is re-estimated per step (new ones always are).
        novelty_refresh_radius_m: Places this close to the robot's place are re-estimated every step.
        novelty_floor_m2: Places whose stored novelty is at most this are not re-estimated.
        novelty_reach_m: A place stands for the spot within this of it: its novelty is the largest of
            its own and that of ``novelty_probes`` points this far away (a coarser fan of half the
            rays), so a place next to a narrow opening is not valued by a single sight line.
        novelty_probes: Points around a place probed for novelty (0: the place itself only).
        novelty_gap_weight: What a novelty ray sees after it slipped between occupied cells closer
            than twice ``novelty.SCREEN_RADIUS_M`` (0.5 m: a gap no door is, where the hits of a
            surface seen at a grazing angle lie apart) counts this much: the probability that such a
            gap is a real opening. 1 counts it fully, as before: on a generated 150 m² house the
            robot then toured 100 m after 94 % to places whose novelty was the inside of furniture
            seen through its grazed face. Measured on 29 runs (11 worlds): 0.5 is best; 0.3 made
            one run drive to its distance cap, 0.7 and 0.85 stopped one at 94 %.
        novelty_publish_delta_m2: A place is republished when its novelty changed by more than this.
        scan_match_enabled: Correct the believed pose by matching each sweep against the grid, so
            that odometry drift does not smear the grid (and the novelty built on it).
        scan_match_shift_m: Largest translation correction tried per step.
        scan_match_shift_step_m: Its lattice step.
        scan_match_turn_rad: Largest heading correction tried per step.
        scan_match_turn_step_rad: Its lattice step.
        scan_match_min_gain: Share of end points a correction must gain to be applied.
        move_check_m: A ``MoveResult`` whose displacement differs from the odometry between two
            observations by more than this is reported as disagreeing (the odometry is used).
        move_check_rad: The same bound for the heading change, radians.
        scan_match_beam_stride: Every k-th beam is matched.
        frontier_places: Link the grid's frontier regions into the map (``link_frontiers``): a place
            at each reachable frontier cluster, chained to the nearest visited place over cells the
            grid shows passable, so unseen space next to a hole of the place graph stays reachable.
        frontier_min_cells: Smallest frontier cluster linked, cells.
        frontier_link_m: Longest grid path from a visited place a frontier is chained along, metres.
        frontier_max: Frontier clusters considered per step (largest first).
        frontier_depth_m: A frontier place's novelty is at least its cluster's length times this, m²
            (12 m² per metre: what 1.0 times the cells times the cell side gave on the 0.05 m grid;
            6 was measured worse on bookstore (d95 45 m against 23) and left a house at 80 %).
        frontier_looked_m: A frontier cluster whose point a visited place within this distance
            sees (a straight line of seen, unoccupied cells) gets no novelty floor: the sweep from
            there would have shown what lies behind it if it could be seen, so what is left is the
            ray casting's (0: a floor whatever was seen).
        kidnap_check_enabled: A localised belief whose lidar sweep contradicts the grid is lost
            (``relocalise.scan_fit``), and a lost one looks for where the sweep fits
            (``relocalise.global_match``).
        kidnap_fit_threshold: Share of the sweep's seen end points that must land on occupied cells
            near the believed pose (the strict fit of ``relocalise.scan_fit``).
        kidnap_fan_fit_threshold: The same for a sweep narrower than a full turn (a rig's field of
            view): a fan's end points see fewer directions, so true poses fit less (``relocalise``).
        kidnap_min_points: Seen end points needed for a verdict (fewer: new ground, no verdict).
        relocalise_fit: Share of the seen end points a re-localisation proposal must fit.
        relocalise_margin: How much better (fit times seen share) it must be than any pose farther
            than ``relocalise_distinct_m``.
        relocalise_distinct_m: Proposals farther apart are different hypotheses.
        relocalise_headings: Headings of the coarse global search.
        relocalise_beams: Beams of the coarse global search.
        relocalise_refine: Coarse candidates refined.
        relocalise_shift_m: Translation window of the refinement, metres.
        relocalise_lattice_m: Spacing of the candidate positions over the seen free cells, metres.
    """

    body: RobotBody = Field(default_factory=RobotBody)
    influence_radius_m: float = Field(default=0.5, gt=0.05, le=10.0)
    sector_reach_m: float = Field(default=1.0, gt=0.05, le=20.0)
    expansion_depth: int = Field(default=10, ge=0, le=32)
    max_targets: int = Field(default=4, ge=1, le=16)
    count_cap: float = Field(default=60.0, gt=0)
    learning: LearningRates = Field(default_factory=LearningRates)
    apply_b_factor: bool = False
    view_learning_rate: float = Field(default=5.0, gt=0)
    view_prior: float = Field(default=0.1, gt=0)
    pose_sigma_m: float = Field(default=0.15, gt=0.001)
    odometry_noise_fraction: float = Field(default=0.1, ge=0.0, le=2.0)
    max_search_radius_m: float = Field(default=10.0, gt=0.1, le=1000.0)
    pose_outlier: float = Field(default=0.01, gt=0.0, lt=1.0)
    transition_weight: float = Field(default=0.5, ge=0.0, le=1.0)
    transition_prior: float = Field(default=1.0, gt=0)
    min_transition_mix: float = Field(default=0.05, gt=0.0, le=1.0)
    lost_threshold: float = Field(default=0.5, gt=0.0, lt=1.0)
    relocalised_threshold: float = Field(default=0.8, gt=0.0, le=1.0)
    localised_radius_m: float = Field(default=1.0, ge=0.0, le=10.0)
    view_conflict_ratio: float = Field(default=10.0, ge=0.0)
    pose_pull_gain: float = Field(default=0.0, ge=0.0, le=1.0)
    failure_statuses: tuple[Literal["blocked", "stalled", "timeout"], ...] = ("blocked", "stalled")
    max_support: int = Field(default=32, ge=1, le=1024)
    min_probability: float = Field(default=1e-6, gt=0.0, lt=0.01)
    view_candidates: int = Field(default=16, ge=0, le=1024)
    learn_min_probability: float = Field(default=0.05, gt=0.0, lt=1.0)
    visibility_enabled: bool = True
    visibility_cell_m: float = Field(default=0.05, gt=0.01, le=2.0)
    visibility_extent_m: float = Field(default=32.0, gt=1.0, le=1000.0)
    novelty_range_m: float = Field(default=12.0, gt=0.1, le=100.0)
    novelty_rays: int = Field(default=72, ge=8, le=1440)
    novelty_step_m: float = Field(default=0.2, gt=0.01, le=2.0)
    novelty_budget: int = Field(default=160, ge=1, le=100_000)
    novelty_refresh_radius_m: float = Field(default=2.5, ge=0.0)
    novelty_floor_m2: float = Field(default=0.05, ge=0.0)
    novelty_reach_m: float = Field(default=0.35, ge=0.0)
    novelty_probes: int = Field(default=0, ge=0, le=16)
    novelty_gap_weight: float = Field(default=0.5, ge=0.0, le=1.0)
    novelty_publish_delta_m2: float = Field(default=0.1, ge=0.0)
    scan_match_enabled: bool = True
    scan_match_shift_m: float = Field(default=0.2, ge=0.0, le=2.0)
    scan_match_shift_step_m: float = Field(default=0.1, gt=0.0)
    scan_match_turn_rad: float = Field(default=0.05, ge=0.0, le=0.5)
    scan_match_turn_step_rad: float = Field(default=0.0125, gt=0.0)
    scan_match_min_gain: float = Field(default=0.03, ge=0.0)
    move_check_m: float = Field(default=0.1, gt=0.0)
    move_check_rad: float = Field(default=0.2, gt=0.0)
    scan_match_beam_stride: int = Field(default=2, ge=1)
    frontier_places: bool = True
    frontier_min_cells: int = Field(default=3, ge=1)
    frontier_link_m: float = Field(default=10.0, gt=0.0)
    frontier_max: int = Field(default=24, ge=0)
    frontier_depth_m: float = Field(default=12.0, ge=0.0)
    frontier_looked_m: float = Field(default=2.0, ge=0.0)
    kidnap_check_enabled: bool = True
    kidnap_fit_threshold: float = Field(default=0.65, ge=0.0, le=1.0)
    kidnap_fan_fit_threshold: float = Field(default=0.55, ge=0.0, le=1.0)
    kidnap_min_points: int = Field(default=30, ge=1)
    relocalise_fit: float = Field(default=0.9, ge=0.0, le=1.0)
    relocalise_margin: float = Field(default=0.1, ge=0.0, le=1.0)
    relocalise_distinct_m: float = Field(default=1.0, gt=0.0)
    relocalise_headings: int = Field(default=48, ge=4, le=720)
    relocalise_beams: int = Field(default=60, ge=8, le=1440)
    relocalise_refine: int = Field(default=12, ge=1, le=200)
    relocalise_shift_m: float = Field(default=0.3, ge=0.0, le=2.0)
    relocalise_lattice_m: float = Field(default=0.5, gt=0.0, le=5.0)

    @field_validator("learning", mode="before")
    @classmethod
    def _preset(cls, value: Any) -> Any:
        if isinstance(value, str):
            if value not in LEARNING_PRESETS:
                raise ValueError(f"unknown learning preset {value!r}, expected one of {sorted(LEARNING_PRESETS)}")
            return LEARNING_PRESETS[value]
        return value

    @model_validator(mode="after")
    def _check(self) -> BeliefConfig:
        if self.relocalised_threshold < self.lost_threshold:
            raise ValueError(f"relocalised_threshold {self.relocalised_threshold} must be >= lost_threshold "
                             f"{self.lost_threshold}")
        if self.sector_reach_m < self.influence_radius_m:
            raise ValueError(f"sector_reach_m {self.sector_reach_m} must be >= influence_radius_m "
                             f"{self.influence_radius_m}")
        return self


class Plausibility(_Model):
    """What an observation may claim relative to the last one; the adapter refuses the rest.

    A refused observation is counted in ``Health.rejected`` and changes nothing. Odometry that jumps
    ``strikes`` observations in a row (the robot was carried, the odometry was reset) is then
    accepted with the dead reckoning re-anchored on it (no displacement for that step).

    Attributes:
        max_speed_mps: Fastest the robot can drive, m/s (the ``Twist`` schema's bound).
        tick_s: Simulated time of one control tick, seconds.
        margin_m: Added to the distance the elapsed ticks allow, metres.
        max_gap_s: Longest time between two observations the distance bound grows with, seconds.
        step_window: Largest step increase from one observation to the next.
        strikes: Consecutive refused odometry jumps after which the new odometry is accepted.
    """

    max_speed_mps: float = Field(default=2.0, gt=0.0, le=100.0)
    tick_s: float = Field(default=0.1, gt=0.0, le=10.0)
    margin_m: float = Field(default=5.0, ge=0.0, le=1000.0)
    max_gap_s: float = Field(default=600.0, gt=0.0)
    step_window: int = Field(default=10_000, ge=1)
    strikes: int = Field(default=3, ge=1)


class BeliefServiceConfig(BeliefConfig):
    """The belief model plus the adapter's own settings.

    Attributes:
        checkpoint_dir: Directory of the checkpoint (a journal record per step, snapshots now and
            then: ``checkpoint.BeliefStore``); None disables checkpoints.
        checkpoint_compact_every: Journal records after which a new snapshot of the whole model is
            written (and a new journal begun).
        top_places: Posterior entries published in ``BeliefState.top_places``.
        grid_publish_every: Publish the ``OccupancyGrid`` every this many observations (0: never;
            it is always served on ``grid_request``).
        plausibility: Bounds of an observation relative to the last one.
    """

    checkpoint_dir: str | None = None
    checkpoint_compact_every: int = Field(default=1000, ge=1)
    top_places: int = Field(default=8, ge=1, le=32)
    grid_publish_every: int = Field(default=5, ge=0)
    plausibility: Plausibility = Field(default_factory=Plausibility)


CONFIG_MODEL = BeliefServiceConfig
"""The model of this service's whole configuration (``runtime.compose.service_config_model`` finds it)."""
