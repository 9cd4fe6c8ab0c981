"""Bus adapter of the belief service: observations in, map deltas and belief states out.

No domain logic: it calls ``core.step``, numbers the messages, makes every step durable
(``checkpoint.BeliefStore``: a journal record per step, snapshots now and then) and answers
``MapSnapshotRequest``. Logging lives here, not in the core.

Meaning checks (``config.plausibility``): an observation whose step is far beyond the last one, whose
odometry moved farther than the robot can drive in the elapsed ticks, or whose move reports such a
displacement is refused (``InputRejected``: counted in ``Health.rejected``, nothing changes); the same
odometry jump seen ``strikes`` times in a row is accepted with the dead reckoning re-anchored.
A checkpoint that cannot be read (no intact snapshot left) or written is a ``ServiceFailure``: the
service stops and says why rather than start an empty map over it or go on without saving.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Iterable
from pathlib import Path

from runtime.bus import Bus
from runtime.files import describe_os_error
from runtime.service import ServiceSpec
from schemas.base import Message
from schemas.belief import BeliefState, GridRequest, MapSnapshot, MapSnapshotRequest, MapUpdate, OccupancyGrid
from schemas.errors import InputRejected, ServiceFailure
from schemas.mission import Mission
from schemas.perception import Observation
from services.belief import checkpoint, core, messages, tiles
from services.belief.config import BeliefServiceConfig
from services.belief.errors import BeliefError

log = logging.getLogger(__name__)

SPEC = ServiceSpec(name="belief", subscribes=(Observation, Mission), publishes=(MapUpdate, BeliefState, OccupancyGrid),
                   serves=((MapSnapshotRequest, MapSnapshot), (GridRequest, OccupancyGrid)),
                   republish=(BeliefState,))


class BeliefHandler:
    """The belief's ``Handler``: owns the current ``core.Belief`` and the message sequence numbers."""

    def __init__(self, config: BeliefServiceConfig) -> None:
        self.config = config
        self.belief = core.initial_belief(config)
        self.map_seq = 0
        self.state_seq = 0
        self.mission: Mission | None = None
        self._any_step = False
        self._strikes = 0
        self._state_sent = False
        self._dir = Path(config.checkpoint_dir) if config.checkpoint_dir else None
        self.store = (checkpoint.BeliefStore(self._dir, compact_every=config.checkpoint_compact_every)
                      if self._dir is not None else None)
        self._restore()
        tiles.warm_up()  # not mid-run, when the grid first grows big enough to keep tiles

    def _restore(self) -> None:
        if self.store is None:
            return
        try:
            restored = self.store.load(self.config)
        except Exception as exc:  # any damage (CheckpointError, a truncated zip, bad arrays): say so and stop
            raise ServiceFailure(f"the checkpoint in {self._dir} cannot be read ({type(exc).__name__}: {exc}); "
                                 "move it aside to start a new map") from exc
        if restored is None:
            return
        for note in restored.notes:
            log.error("belief: checkpoint: %s", note)
        self.belief, self.map_seq, self.state_seq = restored.belief, restored.map_seq, restored.state_seq
        log.info("belief: restored %d places at step %d (map seq %d) from %s",
                 self.belief.places.place_count, self.belief.last_step, self.map_seq, restored.source)

    def handle(self, msg: Message) -> Iterable[Message]:
        """Handle an ``Observation`` (one model step) or a ``Mission``.

        An observation whose step is not newer than the last one handled is a repeat and is ignored,
        unless a ``Mission`` arrived since (perception may start counting again). The map is kept
        across missions.
        """
        if isinstance(msg, Mission):
            if self.mission is None or msg.mission_id != self.mission.mission_id:
                self._any_step = True  # a new mission: perception may start counting again
            self.mission = msg
            return []
        if not isinstance(msg, Observation):
            return []
        if self._is_repeat(msg):
            return self._answer_repeat(msg)
        if msg.step <= self.belief.last_step and self.belief.observations and not self._any_step:
            log.debug("belief: observation step %d already handled (last %d); ignored", msg.step,
                      self.belief.last_step)
            return []
        msg = self._plausible(msg)
        before = self.belief
        self.belief, report = core.step(before, msg, self.config)
        self._any_step = False
        if report.move_disagreed and msg.move is not None:
            log.warning("belief: step %d: move %d reported (%.2f m, %.2f m, %.2f rad), odometry disagrees; "
                        "dead reckoning from odometry", msg.step, msg.move.goal_id, msg.move.believed_dx_m,
                        msg.move.believed_dy_m, msg.move.believed_dyaw_rad)
        self.map_seq += 1
        self.state_seq += 1
        update = messages.map_update(self.belief, report, seq=self.map_seq, config=self.config)
        state = self._state(msg)
        self.checkpoint(before, report, sweep_range_m=msg.scan.range_max_m if msg.scan is not None else None)
        self._state_sent = True
        log.debug("belief: step %d place %d conf %.2f places %d", msg.step, state.current_place_id,
                  state.confidence, state.place_count)
        out: list[Message] = [update, state]
        every = self.config.grid_publish_every
        if every > 0 and self.belief.observations % every == 1 % every:
            grid = messages.occupancy_grid(self.belief)
            if grid is not None:
                out.append(grid.model_copy(update={"stamp_ns": msg.stamp_ns}))
        return out

    def _state(self, obs: Observation) -> BeliefState:
        """The ``BeliefState`` after ``obs``, naming the move and the mission it answers."""
        state = messages.belief_state(self.belief, seq=self.state_seq, map_seq=self.map_seq,
                                      top=self.config.top_places, stamp_ns=obs.stamp_ns)
        return state.model_copy(update={"move_goal_id": obs.move.goal_id if obs.move is not None else -1,
                                        "mission_id": obs.mission_id})

    def _is_repeat(self, obs: Observation) -> bool:
        """The observation handled last, delivered again (perception re-publishes it while the loop is quiet)."""
        last = self.belief.last_odom
        return (self.belief.observations > 0 and obs.step == self.belief.last_step and last is not None
                and obs.tick == last[3])

    def _answer_repeat(self, obs: Observation) -> list[Message]:
        """A repeat is not learned again; a restarted belief that never published this step's state does now."""
        if self._state_sent:
            return []
        self._state_sent = True
        log.info("belief: step %d was handled before a restart; publishing its state again", obs.step)
        return [self._state(obs)]

    def _plausible(self, obs: Observation) -> Observation:
        """``obs`` if it is possible after the last observation, re-anchored after repeated jumps.

        Raises:
            InputRejected: the step, the odometry or the move's displacement is beyond what the robot
                can do since the last observation.
        """
        p = self.config.plausibility
        last_step = self.belief.last_step
        if self.belief.observations and obs.step > last_step + p.step_window:
            raise InputRejected(f"observation step {obs.step} is more than {p.step_window} beyond the last one "
                                f"({last_step})", kind="step_window")
        problems = []
        ref = self.belief.last_odom
        if ref is not None and obs.tick >= ref[3]:
            ticks = obs.tick - ref[3]
            limit = p.max_speed_mps * min(ticks * p.tick_s, p.max_gap_s) + p.margin_m
            jump = math.hypot(obs.odom.x_m - ref[0], obs.odom.y_m - ref[1])
            if jump > limit:
                problems.append(f"odometry moved {jump:.3g} m in {ticks} ticks (at most {limit:.3g} m)")
        move = obs.move
        if move is not None:
            limit = p.max_speed_mps * min(move.duration_s, p.max_gap_s) + p.margin_m
            moved = math.hypot(move.believed_dx_m, move.believed_dy_m)
            if moved > limit:
                problems.append(f"move {move.goal_id} reports {moved:.3g} m in {move.duration_s:.3g} s "
                                f"(at most {limit:.3g} m)")
        if not problems:
            self._strikes = 0
            return obs
        self._strikes += 1
        if self._strikes < p.strikes:
            raise InputRejected(f"observation step {obs.step}: {'; '.join(problems)}", kind="odometry_jump")
        log.warning("belief: step %d: %s, %d times in a row; re-anchoring the dead reckoning there", obs.step,
                    "; ".join(problems), self._strikes)
        self._strikes = 0
        self.belief = dataclasses.replace(self.belief, last_odom=None)
        if move is None:
            return obs
        still = move.model_copy(update={"believed_dx_m": 0.0, "believed_dy_m": 0.0, "believed_dyaw_rad": 0.0})
        return obs.model_copy(update={"move": still})

    def checkpoint(self, before: core.Belief, report: core.StepReport, *, sweep_range_m: float | None) -> None:
        """Make the step just made durable (a journal record; nothing without a checkpoint folder).

        Raises:
            ServiceFailure: the record cannot be written (a full or read-only disk): nothing pretends to save.
        """
        if self.store is None:
            return
        try:
            self.store.commit(before, self.belief, report, map_seq=self.map_seq, state_seq=self.state_seq,
                              sweep_range_m=sweep_range_m)
        except OSError as exc:
            raise ServiceFailure(describe_os_error(exc, f"cannot save the checkpoint of step {self.belief.last_step} "
                                                        f"to {self._dir}")) from exc

    def serve(self, request: Message) -> Message:
        """Answer ``MapSnapshotRequest`` with the whole map, ``GridRequest`` with the occupancy grid.

        Raises:
            BeliefError: a grid was asked for before any lidar sweep.
        """
        if isinstance(request, GridRequest):
            grid = messages.occupancy_grid(self.belief)
            if grid is None:
                raise BeliefError("no occupancy grid yet: no lidar sweep was integrated")
            return grid
        return messages.map_snapshot(self.belief, seq=self.map_seq, config=self.config)


def build(config: BeliefServiceConfig, bus: Bus) -> tuple[ServiceSpec, BeliefHandler]:
    """The spec and handler of the belief service (``service_main``'s factory)."""
    return SPEC, BeliefHandler(config)
