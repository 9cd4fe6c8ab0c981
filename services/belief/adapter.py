"""Bus adapter of the belief service: observations in, map deltas and belief states out.

No domain logic: it calls ``core.step``, numbers the messages, makes every step durable
(``checkpoint.BeliefStore``: a journal record per step, snapshots now and then) and answers
``MapSnapshotRequest``. Logging lives here, not in the core.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from pathlib import Path

from runtime.bus import Bus
from runtime.service import ServiceSpec
from schemas.base import Message
from schemas.belief import BeliefState, GridRequest, MapSnapshot, MapSnapshotRequest, MapUpdate, OccupancyGrid
from schemas.mission import Mission
from schemas.perception import Observation
from services.belief import checkpoint, core, messages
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
        self._dir = Path(config.checkpoint_dir) if config.checkpoint_dir else None
        self.store = (checkpoint.BeliefStore(self._dir, compact_every=config.checkpoint_compact_every)
                      if self._dir is not None else None)
        self._restore()

    def _restore(self) -> None:
        if self.store is None:
            return
        try:
            restored = self.store.load(self.config)
        except (BeliefError, OSError) as exc:
            log.error("belief: checkpoint in %s unusable (%s); starting with an empty map", self._dir, exc)
            return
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
            self.mission = msg
            self._any_step = True
            return []
        if not isinstance(msg, Observation):
            return []
        if msg.step <= self.belief.last_step and self.belief.observations and not self._any_step:
            log.debug("belief: observation step %d already handled (last %d); ignored", msg.step,
                      self.belief.last_step)
            return []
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
        state = messages.belief_state(self.belief, seq=self.state_seq, map_seq=self.map_seq,
                                      top=self.config.top_places, stamp_ns=msg.stamp_ns)
        self.checkpoint(before, report, sweep_range_m=msg.scan.range_max_m if msg.scan is not None else None)
        log.debug("belief: step %d place %d conf %.2f places %d", msg.step, state.current_place_id,
                  state.confidence, state.place_count)
        out: list[Message] = [update, state]
        every = self.config.grid_publish_every
        if every > 0 and self.belief.observations % every == 1 % every:
            grid = messages.occupancy_grid(self.belief)
            if grid is not None:
                out.append(grid.model_copy(update={"stamp_ns": msg.stamp_ns}))
        return out

    def checkpoint(self, before: core.Belief, report: core.StepReport, *, sweep_range_m: float | None) -> None:
        """Make the step just made durable (a journal record; nothing without a checkpoint folder).

        A failure (a full disk) is logged as an error: the step is not persisted, the service goes on.
        """
        if self.store is None:
            return
        try:
            self.store.commit(before, self.belief, report, map_seq=self.map_seq, state_seq=self.state_seq,
                              sweep_range_m=sweep_range_m)
        except OSError as exc:
            log.error("belief: checkpoint to %s failed at step %d (%s); the step is not persisted",
                      self._dir, self.belief.last_step, exc)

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
