"""Belief over topological places: inference, learning and map expansion (de Tinguy et al., ICCAS 2025).

Pure functions only: no zenoh, no clock, no files, no logging. ``step(belief, observation, config)``
returns a new ``Belief`` and a ``StepReport``; the input is never modified.

Glossary (pymdp notation, allowed in this module only):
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
    lambda    signed learning rates (``LearningRates``).

Inference (Eq. 1, one step, in log space):
    log qs(s') = log A_o(o | s') + logsumexp_s [log qs_prev(s) + w_B log B(s' | s, a) + log A_p(s' | s)] - Z
over a candidate set: the previous support, the places near each hypothesis' predicted pose, their
learned targets and the places that have shown the observed view (so vision can re-localise anywhere).

Learning (Eq. 2): for an experienced transition from s (prob qs_prev(s)) to s' (prob qs(s')),
    n[s, a][s'] += lambda * qs(s') * qs_prev(s)            (default, ``apply_b_factor = False``)
    n[s, a][s'] += lambda * qs(s') * qs_prev(s) * B(s'|s,a)  (the paper's Eq. 2 literally)
The B factor is off by default: a multiplicative update has a fixed point at B = 0, so a transition
the model never predicted (every edge to a new place) can never be learned, and a failure would be
forgotten faster the more it is believed. Negative rates floor the count at 0 and add |lambda| to
BLOCKED. Only the rows of the places involved change: O(1) per update.

Believed frame: equal to odometry at the first observation. After a move, believed pose = believed
pose at the start + the displacement since the last observation (yaw included), measured by the
belief itself from the two observations' odometry (``measured_motion``; the ``MoveResult``'s report
is only cross-checked, and used when there is no odometry reference). When the posterior is confident
(localised), the position is then pulled toward the inferred place's pose by ``pose_pull_gain``; if
that place is farther than the influence radius (vision moved the belief) or the belief was lost, it
jumps to it (re-localisation). When lost, pure dead reckoning. The yaw is never corrected (places
have no heading); sector distances are rotated from the odometry frame by believed yaw - odom yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from schemas.geometry import reverse_action, sector_mid, sector_of, wrap_angle
from schemas.motion import MoveStatus
from schemas.perception import Observation
from services.belief.config import BeliefConfig
from services.belief.errors import ObservationError
from services.belief.graph import (
    BLOCKED,
    FloatArray,
    IntArray,
    MapEditor,
    PlaceMap,
    corridor_clear,
    corridor_clear_many,
    rotate_sectors,
    row_total,
)
from services.belief.visibility import (
    RayFan,
    VisibilityGrid,
    expected_novelty,
    frontier_regions,
    geodesic_paths,
    integrate_scan,
    match_scan,
    opaque_mask,
    ray_fan,
)


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, slots=True)
class Belief:
    """Everything the belief remembers between two observations.

    Attributes:
        places: The map.
        q_ids: Place ids of the sparse posterior, shape (k,), most probable first.
        q_probs: Their probabilities, shape (k,), non-negative, sum 1 (empty before the first step).
        believed_x_m: Believed position x (believed frame), metres.
        believed_y_m: Believed position y, metres.
        believed_yaw_rad: Believed heading, radians.
        localised: Whether the posterior is confident enough to learn.
        last_step: ``Observation.step`` of the last observation handled, -1 for none.
        observations: Observations handled.
        view_count: Views known to perception at the last observation.
        grid: What the lidar has seen (believed frame), None before the first observation with a scan.
        novelty_m2: Expected novelty of every place, shape (N,) or shorter (places created after the
            last estimate), m²; NaN where not estimated yet (``visibility.expected_novelty``).
        last_odom: ``(x_m, y_m, yaw_rad, tick)`` of the last observation's odometry (odom frame), the
            reference of the next step's dead reckoning (``measured_motion``); None before.
        frontier_links: ``(visited place, frontier place)`` pairs already chained by
            ``link_frontiers`` (each pair once, so a move that failed is not re-predicted forever).
    """

    places: PlaceMap
    q_ids: IntArray
    q_probs: FloatArray
    believed_x_m: float = 0.0
    believed_y_m: float = 0.0
    believed_yaw_rad: float = 0.0
    localised: bool = False
    last_step: int = -1
    observations: int = 0
    view_count: int = 0
    grid: VisibilityGrid | None = None
    novelty_m2: FloatArray | None = None
    last_odom: tuple[float, float, float, int] | None = None
    frontier_links: frozenset[tuple[int, int]] = frozenset()

    def novelty_of(self, place_id: int) -> float | None:
        """Expected novelty of a place, m², or None when not estimated (no lidar sweep yet)."""
        nov = self.novelty_m2
        if nov is None or place_id >= len(nov) or not math.isfinite(nov[place_id]):
            return None
        return float(nov[place_id])

    @property
    def current_place_id(self) -> int:
        """The most probable place, -1 before the first observation."""
        return int(self.q_ids[0]) if len(self.q_ids) else -1

    @property
    def confidence(self) -> float:
        """Probability of the most probable place."""
        return float(self.q_probs[0]) if len(self.q_probs) else 0.0

    @property
    def entropy_nats(self) -> float:
        """Entropy of the sparse posterior, nats."""
        p = self.q_probs[self.q_probs > 0]
        return float(max(0.0, -np.sum(p * np.log(p))))


@dataclass(frozen=True, slots=True)
class StepReport:
    """What one step changed and why; the adapter turns it into a ``MapUpdate``.

    Attributes:
        changed_places: Ids of the places created or modified, ascending.
        changed_rows: (place_id, action) rows modified, ascending.
        created_places: Ids of the places created in this step.
        learned: Whether learning was applied (the belief was localised before and after).
        relocalised: Whether the belief regained localisation in this step.
        move_disagreed: Whether the move's reported displacement disagreed with the odometry between
            the two observations (the odometry was used; ``measured_motion``).
    """

    changed_places: tuple[int, ...] = ()
    changed_rows: tuple[tuple[int, int], ...] = ()
    created_places: tuple[int, ...] = ()
    learned: bool = False
    relocalised: bool = False
    move_disagreed: bool = False


def initial_belief(config: BeliefConfig) -> Belief:
    """The belief before any observation: an empty map.

    Examples:
        >>> from services.belief.config import BeliefConfig
        >>> initial_belief(BeliefConfig()).places.place_count
        0
    """
    return Belief(places=PlaceMap.empty(max(config.influence_radius_m, 0.25)),
                  q_ids=_readonly(np.zeros(0, dtype=np.int64)), q_probs=_readonly(np.zeros(0)))


def step(belief: Belief, obs: Observation, config: BeliefConfig) -> tuple[Belief, StepReport]:
    """Infer the place, learn, expand the map: one observation.

    Args:
        belief: The belief after the previous observation (not modified).
        obs: The new observation; ``sector_free_m`` must have ``config.body.sector_count`` entries.
        config: Model parameters.

    Returns:
        The new belief and what changed.

    Raises:
        ObservationError: The sector count does not match the configuration.

    Examples:
        >>> from schemas.base import Pose2D
        >>> from services.belief.config import BeliefConfig
        >>> cfg = BeliefConfig()
        >>> obs = Observation(step=0, view_id=0, match_score=1.0, is_new_view=True, view_count=1,
        ...                   sector_free_m=[3.0] * 12, odom=Pose2D(x_m=0.0, y_m=0.0), tick=0)
        >>> b, report = step(initial_belief(cfg), obs, cfg)
        >>> b.current_place_id, b.localised, b.places.place_count > 1
        (0, True, True)
    """
    n = config.body.sector_count
    if len(obs.sector_free_m) != n:
        raise ObservationError(f"observation has {len(obs.sector_free_m)} sectors, expected {n}")
    if belief.places.place_count == 0:
        return _first_step(belief, obs, config)
    result = _step(belief, obs, config, allow_new_place=belief.localised)
    if result is None:
        result = _step(belief, obs, config, allow_new_place=False)
        assert result is not None
    return result


def _first_step(belief: Belief, obs: Observation, config: BeliefConfig) -> tuple[Belief, StepReport]:
    editor = MapEditor(belief.places)
    bx, by, byaw = obs.odom.x_m, obs.odom.y_m, obs.odom.yaw_rad
    origin = editor.add_place(bx, by, visited=True)
    if obs.view_id >= 0:
        editor.add_view(origin, obs.view_id, config.view_learning_rate)
    free = np.asarray(obs.sector_free_m, dtype=np.float64)
    _expand(editor, origin, bx, by, free, 1.0, config)
    grid = integrate_observation(belief.grid, obs, bx, by, byaw, config)
    links, floors = link_frontiers(editor, grid, bx, by, belief.frontier_links, config)
    places = editor.freeze()
    novelty, touched = estimate_novelty(grid, belief.novelty_m2, places, obs, bx, by, config, floors=floors)
    new = Belief(places=places, q_ids=_readonly(np.array([origin], dtype=np.int64)),
                 q_probs=_readonly(np.array([1.0])), believed_x_m=bx, believed_y_m=by, believed_yaw_rad=byaw,
                 localised=True, last_step=obs.step, observations=belief.observations + 1,
                 view_count=obs.view_count, grid=grid, novelty_m2=novelty, last_odom=_odom_key(obs),
                 frontier_links=links)
    return new, _report(editor, learned=True, relocalised=False, created_from=belief.places.place_count,
                        novelty_changed=touched)


def _step(belief: Belief, obs: Observation, config: BeliefConfig, *,
          allow_new_place: bool) -> tuple[Belief, StepReport] | None:
    """One step; None when a place was created for the prediction but the result is not localised."""
    n = config.body.sector_count
    editor = MapEditor(belief.places)
    move = obs.move
    action: int | None = None
    if move is not None and 0 <= move.action < n:
        action = move.action
    (dx, dy, dyaw), disagreed = measured_motion(belief, obs, config)
    px, py = belief.believed_x_m + dx, belief.believed_y_m + dy
    pyaw = wrap_angle(belief.believed_yaw_rad + dyaw)
    prev_place = belief.current_place_id
    off = np.array([belief.believed_x_m, belief.believed_y_m]) - belief.places.xy[prev_place]
    created = -1
    if allow_new_place and not editor.near(px, py, config.influence_radius_m):
        created = editor.add_place(px, py, visited=False)

    ids, probs = infer(editor, belief.q_ids, belief.q_probs, offset=off, displacement=np.array([dx, dy]),
                       action=action, view_id=obs.view_id, view_count=obs.view_count, predicted=(px, py),
                       config=config)
    confidence = float(probs[0])
    threshold = config.lost_threshold if belief.localised else config.relocalised_threshold
    localised = confidence >= threshold and not view_conflict(editor, int(ids[0]), obs.view_id, obs.view_count,
                                                              config)
    if created >= 0 and not localised:
        return None
    place = int(ids[0])
    bx, by = px, py
    if localised:
        gap_x, gap_y = editor.xy[place, 0] - px, editor.xy[place, 1] - py
        if not belief.localised or math.hypot(gap_x, gap_y) > config.influence_radius_m:
            bx, by = float(editor.xy[place, 0]), float(editor.xy[place, 1])
        else:
            bx, by = px + config.pose_pull_gain * gap_x, py + config.pose_pull_gain * gap_y
        if config.scan_match_enabled and obs.scan is not None and belief.grid is not None:
            cx, cy, cyaw = _scan_correction(belief.grid, obs, bx, by, pyaw, config)
            bx, by, pyaw = bx + cx, by + cy, wrap_angle(pyaw + cyaw)
    learned = localised and belief.localised
    if learned and move is not None and action is not None and move.status != MoveStatus.CANCELLED:
        learn_transitions(editor, belief.q_ids, belief.q_probs, ids, probs, action=action,
                          status=move.status, target_place_id=move.target_place_id, config=config)
    if localised:
        if obs.view_id >= 0:
            for t, pt in _top(ids, probs, config.learn_min_probability):
                editor.add_view(t, obs.view_id, config.view_learning_rate * pt)
        editor.set_visited(place)
        free = rotate_sectors(obs.sector_free_m, pyaw - obs.odom.yaw_rad)
        _expand(editor, place, bx, by, free, confidence, config)
    grid, novelty, touched, links = belief.grid, belief.novelty_m2, (), belief.frontier_links
    floors: dict[int, float] = {}
    if localised:
        grid = integrate_observation(grid, obs, float(bx), float(by), pyaw, config)
        links, floors = link_frontiers(editor, grid, float(bx), float(by), links, config)
    places = editor.freeze()
    if localised:
        novelty, touched = estimate_novelty(grid, novelty, places, obs, float(editor.xy[place, 0]),
                                            float(editor.xy[place, 1]), config, floors=floors)
    new = Belief(places=places, q_ids=_readonly(ids), q_probs=_readonly(probs), believed_x_m=float(bx),
                 believed_y_m=float(by), believed_yaw_rad=pyaw, localised=localised, last_step=obs.step,
                 observations=belief.observations + 1, view_count=max(belief.view_count, obs.view_count),
                 grid=grid, novelty_m2=novelty, last_odom=_odom_key(obs), frontier_links=links)
    report = _report(editor, learned=learned, relocalised=localised and not belief.localised,
                     created_from=belief.places.place_count, novelty_changed=touched)
    if disagreed:
        report = replace(report, move_disagreed=True)
    return new, report


def _odom_key(obs: Observation) -> tuple[float, float, float, int]:
    return float(obs.odom.x_m), float(obs.odom.y_m), float(obs.odom.yaw_rad), int(obs.tick)


def measured_motion(belief: Belief, obs: Observation,
                    config: BeliefConfig) -> tuple[tuple[float, float, float], bool]:
    """The robot's displacement since the last observation, believed frame: ``(dx_m, dy_m, dyaw_rad)``.

    The belief's own dead reckoning: the odometry difference between the previous observation and
    this one, rotated into the believed frame by ``believed_yaw - odom_yaw`` at the previous
    observation. The robot stands still between an observation and the next move (lockstep), so
    this equals what the ``MoveResult`` reports unless the report is stale or wrong (e.g. a move
    started from an old odometry pose reports a half turn the robot never made). Without a usable
    reference (first step after a restore, the odometry tick went back: a restarted simulator) the
    ``MoveResult``'s displacement is used (zero without one).

    Args:
        belief: The belief before this observation (``last_odom``, believed heading).
        obs: The observation (``odom``, ``tick``, ``move``).
        config: ``move_check_m`` / ``move_check_rad``: the disagreement that is reported.

    Returns:
        The displacement and whether the move's report disagreed with it by more than the bounds.
    """
    move = obs.move
    reported = (move.believed_dx_m, move.believed_dy_m, move.believed_dyaw_rad) if move is not None else None
    ref = belief.last_odom
    if ref is None or obs.tick < ref[3]:
        return reported or (0.0, 0.0, 0.0), False
    ox, oy = obs.odom.x_m - ref[0], obs.odom.y_m - ref[1]
    rot = belief.believed_yaw_rad - ref[2]
    c, s = math.cos(rot), math.sin(rot)
    measured = (c * ox - s * oy, s * ox + c * oy, wrap_angle(obs.odom.yaw_rad - ref[2]))
    if reported is None:
        return measured, False
    gap_m = math.hypot(measured[0] - reported[0], measured[1] - reported[1])
    gap_rad = abs(wrap_angle(measured[2] - reported[2]))
    return measured, gap_m > config.move_check_m or gap_rad > config.move_check_rad


def _report(editor: MapEditor, *, learned: bool, relocalised: bool, created_from: int,
            novelty_changed: tuple[int, ...] = ()) -> StepReport:
    return StepReport(changed_places=tuple(sorted(editor.changed_places | set(novelty_changed))),
                      changed_rows=tuple(sorted(editor.changed_rows)),
                      created_places=tuple(range(created_from, editor.place_count)),
                      learned=learned, relocalised=relocalised)


def _top(ids: IntArray, probs: FloatArray, floor: float, limit: int = 3) -> list[tuple[int, float]]:
    return [(int(i), float(p)) for i, p in zip(ids[:limit], probs[:limit], strict=True) if p >= floor]


# --- visibility and expected novelty ----------------------------------------------------------------


def _scan_correction(grid: VisibilityGrid, obs: Observation, x_m: float, y_m: float, yaw_rad: float,
                     config: BeliefConfig) -> tuple[float, float, float]:
    """Believed-pose correction from matching the sweep against the grid (``visibility.match_scan``)."""
    scan = obs.scan
    assert scan is not None
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)[:: config.scan_match_beam_stride]
    angles = (scan.angle_min_rad + scan.angle_increment_rad * np.arange(scan.beam_count))[
        :: config.scan_match_beam_stride]
    return match_scan(grid, ranges, angles, x_m=x_m, y_m=y_m, yaw_rad=yaw_rad, range_max_m=scan.range_max_m,
                      max_shift_m=config.scan_match_shift_m, shift_step_m=config.scan_match_shift_step_m,
                      max_turn_rad=config.scan_match_turn_rad, turn_step_rad=config.scan_match_turn_step_rad,
                      min_gain=config.scan_match_min_gain)


def update_visibility(grid: VisibilityGrid | None, novelty: FloatArray | None, places: PlaceMap, obs: Observation,
                      x_m: float, y_m: float, yaw_rad: float, place_x_m: float, place_y_m: float,
                      config: BeliefConfig) -> tuple[VisibilityGrid | None, FloatArray | None, tuple[int, ...]]:
    """``integrate_observation`` then ``estimate_novelty``: the grid, the novelty and the changed places."""
    if not config.visibility_enabled or obs.scan is None:
        return grid, novelty, ()
    grid = integrate_observation(grid, obs, x_m, y_m, yaw_rad, config)
    novelty, changed = estimate_novelty(grid, novelty, places, obs, place_x_m, place_y_m, config)
    return grid, novelty, changed


def integrate_observation(grid: VisibilityGrid | None, obs: Observation, x_m: float, y_m: float, yaw_rad: float,
                          config: BeliefConfig) -> VisibilityGrid | None:
    """The grid after the observation's lidar sweep at the believed pose (unchanged without a sweep).

    Args:
        grid: The grid before, None if no sweep was integrated yet (then one is centred here).
        obs: The observation (``scan`` may be None).
        x_m: Believed x of the robot, metres.
        y_m: Believed y, metres.
        yaw_rad: Believed heading of the robot, radians.
        config: ``visibility_*``.
    """
    scan = obs.scan
    if not config.visibility_enabled or scan is None:
        return grid
    if grid is None:
        grid = VisibilityGrid.empty(x_m, y_m, extent_m=config.visibility_extent_m, cell_m=config.visibility_cell_m)
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)
    angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(scan.beam_count)
    return integrate_scan(grid, ranges, angles, x_m=x_m, y_m=y_m, yaw_rad=yaw_rad, range_min_m=scan.range_min_m,
                          range_max_m=scan.range_max_m)


def estimate_novelty(grid: VisibilityGrid | None, novelty: FloatArray | None, places: PlaceMap, obs: Observation,
                     place_x_m: float, place_y_m: float, config: BeliefConfig, *,
                     floors: dict[int, float] | None = None) -> tuple[FloatArray | None, tuple[int, ...]]:
    """Re-estimate some places' expected novelty after a sweep (nothing without one).

    Only a bounded set of places is re-estimated per step (``novelty_budget``): every place never
    estimated, the places within ``novelty_refresh_radius_m`` of the robot's place, then the places
    with the largest stored novelty (novelty only falls as cells get seen, so a stored value is an
    upper bound and the largest ones are those the planner would chase).

    Args:
        grid: The grid after the sweep.
        novelty: Stored novelty per place (m², NaN = never), or None.
        places: The map after this step.
        obs: The observation (``scan`` may be None: nothing changes).
        place_x_m: x of the place the robot is at, metres.
        place_y_m: y of that place, metres.
        config: Model parameters.
        floors: Place id -> least novelty, m² (the frontier places of ``link_frontiers``: a sight
            line through a slit the dilated ray casting cannot pass still promises that much).

    Returns:
        ``(novelty, changed)``: per-place novelty (shape (N,)) and the ids of the places whose
        novelty changed by more than ``novelty_publish_delta_m2`` (or was new).
    """
    scan = obs.scan
    if not config.visibility_enabled or scan is None or grid is None:
        return novelty, ()
    n = places.place_count
    old = np.full(n, np.nan)
    if novelty is not None:
        old[: min(n, len(novelty))] = novelty[:n]
    fresh = np.flatnonzero(~np.isfinite(old))
    near = np.array(places.near(place_x_m, place_y_m, config.novelty_refresh_radius_m), dtype=np.int64)
    floor_ids = np.array(sorted(floors or {}), dtype=np.int64)
    chosen = np.union1d(np.union1d(fresh, near), floor_ids)
    room = config.novelty_budget - len(chosen)
    if room > 0:
        stored = np.where(np.isfinite(old), old, -1.0)
        stored[chosen] = -1.0
        worth = np.flatnonzero(stored > config.novelty_floor_m2)
        if len(worth) > room:
            worth = worth[np.argsort(-stored[worth], kind="stable")[:room]]
        chosen = np.union1d(chosen, worth)
    range_m = min(config.novelty_range_m, scan.range_max_m)
    fan = ray_fan(range_m, rays=config.novelty_rays, step_m=config.novelty_step_m)
    values = _place_novelty(grid, places.xy[chosen], fan, range_m, config) if len(chosen) else np.zeros(0)
    if floor_ids.size:
        at = np.searchsorted(chosen, floor_ids)
        values[at] = np.maximum(values[at], [floors[int(i)] for i in floor_ids])  # type: ignore[index]
    new = old.copy()
    new[chosen] = values
    prev = old[chosen]
    moved = ~np.isfinite(prev) | (np.abs(values - np.nan_to_num(prev)) > config.novelty_publish_delta_m2)
    return _readonly(new), tuple(int(i) for i in chosen[moved])


def link_frontiers(editor: MapEditor, grid: VisibilityGrid | None, x_m: float, y_m: float,
                   linked: frozenset[tuple[int, int]],
                   config: BeliefConfig) -> tuple[frozenset[tuple[int, int]], dict[int, float]]:
    """Make the grid's reachable frontier regions places the planner can reach, in place on ``editor``.

    The place graph only grows along free sectors from where the robot stood, so unseen space can
    sit behind a *hole*: a chain of hypothetical places no reachable place has a transition into
    (its visited neighbour only has BLOCKED counts that way, from the coarse sector distances). The
    grid knows better. For each frontier cluster (``visibility.frontier_regions``: seen-free cells
    with the robot's clearance, connected to the robot, next to unseen cells), largest first:

    - its place is the nearest place within the influence radius of the cluster's point that was a
      frontier place before, else the nearest place, else a new hypothetical place there (a visited
      one: nothing to do);
    - the nearest visited place within ``frontier_link_m`` along reachable cells
      (``visibility.geodesic_paths``) is chained to it: places every ``step_m`` along the path (merged with a
      place within the influence radius: this re-links an orphaned chain), each consecutive pair
      getting the predicted rates, the forward count raised to at least the row's BLOCKED count so
      the link is not below the planner's reachability cut-off;
    - each (visited, frontier) pair once (``linked``): a move that failed there is not re-predicted;
    - the frontier place's novelty is at least ``frontier_depth_m`` times the cluster's length
      (cells times ``cell_m``), m², while the cluster exists and the place is unvisited (once
      visited, the frontier is the ray casting's alone: every frontier is worth one visit at most).

    Args:
        editor: The map being edited.
        grid: The grid after this step's sweep (None: nothing happens).
        x_m: Robot x, believed frame, metres.
        y_m: Robot y, metres.
        linked: Pairs chained before.
        config: ``frontier_*``, ``body``, ``influence_radius_m``, ``learning``.

    Returns:
        ``linked`` plus the pairs chained now, and the novelty floor of the frontier places (m²).
    """
    if grid is None or not config.frontier_places or config.frontier_max == 0:
        return linked, {}
    fr = frontier_regions(grid, x_m, y_m, clearance_m=config.body.radius_m, min_cells=config.frontier_min_cells)
    if len(fr.points) == 0:
        return linked, {}
    out = set(linked)
    floors: dict[int, float] = {}
    visited = np.flatnonzero(np.array([editor.visited(p) for p in range(editor.place_count)], dtype=bool))
    targets = {t for _, t in out}
    todo: list[tuple[int, float, float, int]] = []
    for (px, py), size in zip(fr.points[: config.frontier_max], fr.sizes[: config.frontier_max], strict=True):
        close = editor.near(float(px), float(py), config.influence_radius_m)
        before = [c for c in close if c in targets]
        target = before[0] if before else (close[0] if close else -1)
        if target >= 0 and editor.visited(target):
            continue
        if target in targets:  # chained before: no new path search (the costly part) while still reachable
            if not fr.passable(grid, (float(editor.xy[target, 0]), float(editor.xy[target, 1])),
                               (float(editor.xy[target, 0]), float(editor.xy[target, 1]))):
                continue
            floors[target] = max(floors.get(target, 0.0), config.frontier_depth_m * int(size) * grid.cell_m)
            continue
        todo.append((target, float(px), float(py), int(size)))
    if not todo or visited.size == 0:
        return linked, floors
    paths = geodesic_paths(fr, grid, editor.xy[visited], np.array([(x, y) for _, x, y, _ in todo]),
                           limit_m=config.frontier_link_m)
    for (target, px, py, size), found in zip(todo, paths, strict=True):
        if found is None:
            continue
        source = int(visited[found[0]])
        if target < 0:
            target = editor.add_place(px, py, visited=False)
        floors[target] = max(floors.get(target, 0.0), config.frontier_depth_m * size * grid.cell_m)
        if (source, target) not in out:
            out.add((source, target))
            _chain(editor, source, target, found[1], config)
    return frozenset(out), floors


def _chain(editor: MapEditor, source: int, target: int, path: FloatArray, config: BeliefConfig) -> None:
    """Predicted transitions source -> target along a grid path (shape (k, 2), metres), a place every ``step_m``."""
    n = config.body.sector_count
    rates = config.learning
    kw = {"max_targets": config.max_targets, "count_cap": config.count_cap}
    seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(along[-1])
    hops = max(1, int(math.ceil(total / config.body.step_m - 0.25)))
    nodes = [source]
    for j in range(1, hops):
        k = min(int(np.searchsorted(along, total * j / hops)), len(path) - 1)
        x, y = float(path[k, 0]), float(path[k, 1])
        close = editor.near(x, y, config.influence_radius_m)
        node = close[0] if close else editor.add_place(x, y, visited=False)
        if node != nodes[-1] and node != target:
            nodes.append(node)
    nodes.append(target)
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        vx, vy = editor.xy[b] - editor.xy[a]
        act = sector_of(math.atan2(vy, vx), n)
        back = reverse_action(act, n)
        for frm, to, action, rate in ((a, b, act, rates.predicted_forward), (b, a, back, rates.predicted_reverse)):
            row = dict(editor.row(frm, action))
            need = max(rate, row.get(BLOCKED, 0.0) - row.get(to, 0.0))
            editor.update_row(frm, action, to, need, **kw)


# --- inference -------------------------------------------------------------------------------------


def _place_novelty(grid: VisibilityGrid, xy: FloatArray, fan: RayFan, range_m: float,
                   config: BeliefConfig) -> FloatArray:
    """Expected novelty of places (m², shape (P,)): the largest over each place and its probes.

    The probes are ``novelty_probes`` points at ``novelty_reach_m`` around the place (those in a
    seen occupied cell are skipped), cast with a fan of half the rays and twice the radial step.
    """
    opaque = opaque_mask(grid)
    values = expected_novelty(grid, xy, fan, opaque=opaque)
    k = config.novelty_probes
    if k == 0 or config.novelty_reach_m <= 0 or len(xy) == 0:
        return values
    theta = 2.0 * math.pi * np.arange(k) / k
    offsets = config.novelty_reach_m * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    probes = (xy[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    rows, cols, inside = grid.cells(probes[:, 0], probes[:, 1])
    ok = ~(inside & opaque[rows, cols])
    coarse = ray_fan(range_m, rays=max(8, config.novelty_rays // 2), step_m=2.0 * config.novelty_step_m)
    probed = np.zeros(len(probes))
    if ok.any():
        probed[ok] = expected_novelty(grid, probes[ok], coarse, opaque=opaque)
    return np.maximum(values, probed.reshape(len(xy), k).max(axis=1))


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
    radius = 3.0 * sigma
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


# --- learning --------------------------------------------------------------------------------------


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
    sources = _top(prev_ids, prev_probs, config.learn_min_probability)
    arrivals = _top(ids, probs, config.learn_min_probability)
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


# --- map expansion ---------------------------------------------------------------------------------


def _expand(editor: MapEditor, place: int, bx: float, by: float, free: FloatArray, weight: float,
            config: BeliefConfig) -> None:
    """Predicted transitions and hypothetical places along free sectors, from the robot's position.

    For each sector k: the target is the nearest existing place in the sector within
    ``sector_reach_m``, else a point ``step_m`` along the mid-angle (merged with a place within the
    influence radius, else created as a hypothetical place). If a robot-wide corridor to it is free
    (``corridor_clear``: never beyond free distance minus robot radius, neighbouring sectors
    included), the row n[place, k] gains ``predicted_forward`` (reverse: ``predicted_reverse``);
    otherwise the target loses ``predicted_blocked_*`` and BLOCKED gains as much. Free sectors
    continue as a chain of up to ``expansion_depth`` places, each corridor-checked from the robot.

    Args:
        editor: The map being edited.
        place: The place the robot is at (most probable).
        bx: Robot x, believed frame, metres.
        by: Robot y, metres.
        free: Free distance per sector in the believed frame, shape (n,), metres.
        weight: qs(place), scales every update.
        config: Model parameters.
    """
    n = config.body.sector_count
    rates = config.learning
    kw = {"max_targets": config.max_targets, "count_cap": config.count_cap}
    radius = config.body.radius_m
    nearest: dict[int, int] = {}
    for p in editor.near(bx, by, config.sector_reach_m):
        if p == place:
            continue
        ox, oy = editor.xy[p, 0] - bx, editor.xy[p, 1] - by
        if math.hypot(ox, oy) < 1e-6:
            continue
        nearest.setdefault(sector_of(math.atan2(oy, ox), n), p)
    depth = max(1, config.expansion_depth)
    mids = np.array([sector_mid(k, n) for k in range(n)])
    steps = np.arange(1, depth + 1) * config.body.step_m
    points = np.stack([np.outer(steps, np.cos(mids)), np.outer(steps, np.sin(mids))], axis=-1)  # (depth, n, 2)
    clear = corridor_clear_many(points.reshape(-1, 2), free, radius_m=radius).reshape(depth, n)
    existing_ids = sorted(set(nearest.values()))
    existing_clear: dict[int, bool] = {}
    if existing_ids:
        offsets = editor.xy[np.array(existing_ids)] - (bx, by)
        ok = corridor_clear_many(offsets, free, radius_m=radius)
        existing_clear = {p: bool(c) for p, c in zip(existing_ids, ok, strict=True)}

    for k in range(n):
        target = nearest.get(k, -1)
        if target >= 0:
            is_clear = existing_clear[target]
        else:
            is_clear = bool(clear[0, k])
            if is_clear and config.expansion_depth > 0:
                target = _merge_or_create(editor, bx, by, points[0, k], free, place, config)
        back = reverse_action(k, n)
        if target >= 0 and is_clear:
            editor.update_row(place, k, target, rates.predicted_forward * weight, **kw)
            editor.update_row(target, back, place, rates.predicted_reverse * weight, **kw)
        elif target >= 0:
            editor.update_row(place, k, target, rates.predicted_blocked_forward * weight, **kw)
            editor.update_row(place, k, BLOCKED, -rates.predicted_blocked_forward * weight, **kw)
            editor.update_row(target, back, place, rates.predicted_blocked_reverse * weight, **kw)
            editor.update_row(target, back, BLOCKED, -rates.predicted_blocked_reverse * weight, **kw)
        elif not is_clear:
            editor.update_row(place, k, BLOCKED, -rates.predicted_blocked_forward * weight, **kw)
        if not is_clear or target < 0:
            continue
        previous = target
        for j in range(1, config.expansion_depth):
            if not clear[j, k]:
                break
            nxt = _merge_or_create(editor, bx, by, points[j, k], free, place, config)
            if nxt < 0 or nxt == previous:
                continue
            vx, vy = editor.xy[nxt] - editor.xy[previous]
            act = sector_of(math.atan2(vy, vx), n)
            editor.update_row(previous, act, nxt, rates.predicted_forward * weight, **kw)
            editor.update_row(nxt, reverse_action(act, n), previous, rates.predicted_reverse * weight, **kw)
            previous = nxt


def _merge_or_create(editor: MapEditor, bx: float, by: float, offset: FloatArray, free: FloatArray,
                     place: int, config: BeliefConfig) -> int:
    """The place for a free point: an existing one within the influence radius, or a new one; -1 if none.

    An existing place is used only if the corridor to it is free too; the robot's own place is never
    a target.
    """
    x, y = bx + float(offset[0]), by + float(offset[1])
    close = editor.near(x, y, config.influence_radius_m)
    if close:
        existing = close[0]
        if existing == place:
            return -1
        ox, oy = editor.xy[existing, 0] - bx, editor.xy[existing, 1] - by
        return existing if corridor_clear(ox, oy, free, radius_m=config.body.radius_m) else -1
    return editor.add_place(x, y, visited=False)
