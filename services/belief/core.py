"""Belief over topological places: one step of the perception half of the loop (de Tinguy et al., ICCAS 2025).

Pure functions only: no zenoh, no clock, no files, no logging. ``step(belief, observation, config)``
returns a new ``Belief`` and a ``StepReport``; the input is never modified. A step runs the stages
of the loop, each in its own module:

1. dead reckoning (``measured_motion``, here): the displacement since the last observation;
2. inference (``inference``, Eq. 1): the posterior over places from the motion, the learned
   transitions and the view;
3. learning (``learning``, Eq. 2): the transition of the move, the view counts of the place;
4. expansion (``expansion``): hypothetical places and predicted transitions along free sectors;
5. visibility (``visibility``): the lidar sweep into the grid, a scan match of the believed pose;
6. frontiers (``frontiers``): reachable frontier clusters chained into the place graph;
7. novelty (``novelty``): what each place would reveal, the planner's information gain.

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

from schemas.geometry import wrap_angle
from schemas.motion import MoveStatus
from schemas.perception import Observation
from services.belief.config import BeliefConfig
from services.belief.errors import ObservationError
from services.belief.expansion import expand_sectors, rotate_sectors
from services.belief.frontiers import link_frontiers
from services.belief.graph import FloatArray, IntArray, MapEditor, PlaceMap, readonly
from services.belief.gridstate import GridState, derive
from services.belief.inference import infer, local_mass, view_conflict
from services.belief.learning import learn_transitions, top_hypotheses
from services.belief.novelty import estimate_novelty
from services.belief.relocalise import CoarseBlocks, Fit, GridFit, global_match, is_kidnapped, scan_fit
from services.belief.sweep import looked_sectors
from services.belief.visibility import VisibilityGrid, integrate_observation, scan_correction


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
        derived: What ``grid`` implies (passable cells, frontier band), kept so that the next sweep
            updates it where it changed the grid (``gridstate.derive``); None: computed when needed
            (not checkpointed: rebuilt from the grid after a restore).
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
    derived: GridState | None = None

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
                  q_ids=readonly(np.zeros(0, dtype=np.int64)), q_probs=readonly(np.zeros(0)))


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
    grid = integrate_observation(belief.grid, obs, bx, by, byaw, config)
    derived = _derived(belief, grid, config)
    passable = derived.passage(grid) if grid is not None and derived is not None else None
    expand_sectors(editor, origin, bx, by, free, 1.0, config, passable,
                   looked_sectors(obs.scan, byaw, config.body.sector_count))
    links, floors = link_frontiers(editor, grid, bx, by, belief.frontier_links, config, passable=passable,
                                   band=derived.band if derived is not None else None,
                                   tiles=derived.tiles if derived is not None else None)
    places = editor.freeze()
    novelty, touched = estimate_novelty(grid, belief.novelty_m2, places, obs, bx, by, config, floors=floors,
                                        opaque=derived.opaque if derived is not None else None,
                                        screen=derived.screen if derived is not None else None)
    new = Belief(places=places, q_ids=readonly(np.array([origin], dtype=np.int64)),
                 q_probs=readonly(np.array([1.0])), believed_x_m=bx, believed_y_m=by, believed_yaw_rad=byaw,
                 localised=True, last_step=obs.step, observations=belief.observations + 1,
                 view_count=obs.view_count, grid=grid, novelty_m2=novelty, last_odom=_odom_key(obs),
                 frontier_links=links, derived=derived)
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
    confidence = local_mass(editor.xy, ids, probs, radius_m=config.localised_radius_m)
    threshold = config.lost_threshold if belief.localised else config.relocalised_threshold
    localised = confidence >= threshold and not view_conflict(editor, int(ids[0]), obs.view_id, obs.view_count,
                                                              config)
    lidar: Fit | None = None
    if config.kidnap_check_enabled and obs.scan is not None and belief.grid is not None:
        gf = GridFit(belief.grid, blocks=_fit_blocks(belief))
        localised, lidar = lidar_verdict(gf, belief, obs, editor, int(ids[0]), localised, (px, py, pyaw), config)
    if created >= 0 and not localised:
        return None
    if lidar is not None:  # the lidar says where the robot is: its nearest place is where the belief puts it
        ids, probs = _places_at(editor, lidar.x_m, lidar.y_m, ids, probs)
    place = int(ids[0])
    bx, by = px, py
    if lidar is not None:
        bx, by, pyaw = lidar.x_m, lidar.y_m, lidar.yaw_rad
    elif localised:
        if not belief.localised:  # re-localised: the evidence moved the belief to that place
            bx, by = float(editor.xy[place, 0]), float(editor.xy[place, 1])
        if config.scan_match_enabled and obs.scan is not None and belief.grid is not None:
            cx, cy, cyaw = scan_correction(belief.grid, obs, bx, by, pyaw, config)
            bx, by, pyaw = bx + cx, by + cy, wrap_angle(pyaw + cyaw)
        if belief.localised:
            gap_x, gap_y = editor.xy[place, 0] - bx, editor.xy[place, 1] - by
            if math.hypot(gap_x, gap_y) <= config.influence_radius_m:
                bx, by = bx + config.pose_pull_gain * gap_x, by + config.pose_pull_gain * gap_y
    learned = localised and belief.localised
    if learned and move is not None and action is not None and move.status != MoveStatus.CANCELLED:
        learn_transitions(editor, belief.q_ids, belief.q_probs, ids, probs, action=action,
                          status=move.status, target_place_id=move.target_place_id, config=config)
    if localised:
        if obs.view_id >= 0:
            for t, pt in top_hypotheses(ids, probs, config.learn_min_probability):
                editor.add_view(t, obs.view_id, config.view_learning_rate * pt)
        editor.set_visited(place)
    grid, novelty, touched, links = belief.grid, belief.novelty_m2, (), belief.frontier_links
    derived = belief.derived
    floors: dict[int, float] = {}
    if localised:
        grid = integrate_observation(grid, obs, float(bx), float(by), pyaw, config)
        derived = _derived(belief, grid, config)
        passable = derived.passage(grid) if grid is not None and derived is not None else None
        free = rotate_sectors(obs.sector_free_m, pyaw - obs.odom.yaw_rad)
        expand_sectors(editor, place, bx, by, free, confidence, config, passable, looked_sectors(obs.scan, pyaw, n))
        links, floors = link_frontiers(editor, grid, float(bx), float(by), links, config, passable=passable,
                                       band=derived.band if derived is not None else None,
                                       tiles=derived.tiles if derived is not None else None)
    places = editor.freeze()
    if localised:
        novelty, touched = estimate_novelty(grid, novelty, places, obs, float(editor.xy[place, 0]),
                                            float(editor.xy[place, 1]), config, floors=floors,
                                            opaque=derived.opaque if derived is not None else None,
                                            screen=derived.screen if derived is not None else None)
    new = Belief(places=places, q_ids=readonly(ids), q_probs=readonly(probs), believed_x_m=float(bx),
                 believed_y_m=float(by), believed_yaw_rad=pyaw, localised=localised, last_step=obs.step,
                 observations=belief.observations + 1, view_count=max(belief.view_count, obs.view_count),
                 grid=grid, novelty_m2=novelty, last_odom=_odom_key(obs), frontier_links=links, derived=derived)
    report = _report(editor, learned=learned, relocalised=localised and not belief.localised,
                     created_from=belief.places.place_count, novelty_changed=touched)
    if disagreed:
        report = replace(report, move_disagreed=True)
    return new, report


LOST_SEEN_SHARE = 0.3
"""A lost belief's sweep confirms the dead-reckoned pose when at least this share of it lies in seen cells."""


def lidar_verdict(gf: GridFit, belief: Belief, obs: Observation, editor: MapEditor, place: int, localised: bool,
                  predicted: tuple[float, float, float], config: BeliefConfig) -> tuple[bool, Fit | None]:
    """What the lidar says about the localisation (``relocalise``): ``(localised, pose the lidar sets or None)``.

    - Localised by the views and the motion: the sweep must fit the grid where the belief would put
      the robot (the inferred place's pose when regaining localisation, else the dead-reckoned one),
      else the robot was carried away (a kidnapping) and the belief is lost.
    - Lost before this step: if the sweep fits at the dead-reckoned pose (the last step's proposal
      moved by odometry: 90 % of the end points in seen cells on or next to an occupied one, the
      strict fit not contradicting it, a place near), the lidar confirms it: localised there. This
      also holds on new ground, where a third of the sweep in seen cells is enough (a belief whose
      posterior spread over the hypothetical places of a new room stayed lost for 28 steps with a
      pose 0.1 m right), and it wins over views that would jump the belief farther than the
      influence radius: odometry continuity decides between look-alike rooms (a generated house:
      an 8 m jump, then 300 steps "localised" 7 m off).
    - Lost now and the sweep contradicts the grid: the pose where it fits unambiguously
      (``global_match``) is proposed; the belief moves there but stays lost until the next step
      confirms it. (Lost on new ground, where the sweep says nothing, nothing is proposed.)
    """
    px, py, pyaw = predicted
    scan = obs.scan
    assert scan is not None
    contradicted = False
    here: Fit | None = None
    fits_here = False
    if not belief.localised:
        here = scan_fit(gf, scan, px, py, pyaw, config)
        strict_here = scan_fit(gf, scan, px, py, pyaw, config, strict=True)
        contradicted = is_kidnapped(strict_here, config)
        fits_here = (here.points >= config.kidnap_min_points and here.fit >= config.relocalise_fit
                     and here.seen >= LOST_SEEN_SHARE and not contradicted
                     and bool(editor.near(here.x_m, here.y_m, config.sector_reach_m)))
    if localised:
        if belief.localised:
            x, y = px, py
        else:
            x, y = float(editor.xy[place, 0]), float(editor.xy[place, 1])
            if fits_here and math.hypot(x - px, y - py) > config.influence_radius_m:
                return True, here  # the views would jump far; the sweep fits where odometry says
        if not is_kidnapped(scan_fit(gf, scan, x, y, pyaw, config, strict=True), config):
            return True, None
        contradicted = True
    if fits_here:
        return True, here
    return False, global_match(gf, scan, config) if contradicted else None


def _places_at(editor: MapEditor, x_m: float, y_m: float, ids: IntArray,
               probs: FloatArray) -> tuple[IntArray, FloatArray]:
    """The posterior of a pose the lidar set: its nearest place, certain (the old one if no place is near)."""
    near = editor.near(x_m, y_m, 3.0)
    if not near:
        return ids, probs
    return readonly(np.array([near[0]], dtype=np.int64)), readonly(np.array([1.0]))


def _derived(belief: Belief, grid: VisibilityGrid | None, config: BeliefConfig) -> GridState | None:
    """What ``grid`` (this step's, integrated from ``belief.grid``) implies, from what the last one did."""
    if grid is None:
        return None
    return derive(belief.derived, grid, parent=belief.grid, radius_m=config.body.radius_m)


def _fit_blocks(belief: Belief) -> CoarseBlocks | None:
    """The kept coarse cells of ``belief.grid`` (``GridState.fit_blocks``), if its masks describe it."""
    d = belief.derived
    if d is None or belief.grid is None or d.seen is not belief.grid.seen:
        return None
    return d.fit_blocks()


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
