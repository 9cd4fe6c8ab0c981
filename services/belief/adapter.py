"""Bus adapter of the belief service: observations in, map deltas and belief states out.

No domain logic: it calls ``core.step``, numbers the messages, checkpoints after every step and
answers ``MapSnapshotRequest``. Logging lives here, not in the core.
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
        self._restore()

    def _restore(self) -> None:
        if self._dir is None:
            return
        try:
            restored = checkpoint.load(self._dir, self.config)
        except BeliefError:
            log.exception("belief: checkpoint in %s unusable; starting with an empty map", self._dir)
            return
        if restored is not None:
            self.belief, self.map_seq, self.state_seq = restored
            log.info("belief: restored %d places at step %d (map seq %d) from %s",
                     self.belief.places.place_count, self.belief.last_step, self.map_seq, self._dir)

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
        self.belief, report = core.step(self.belief, msg, self.config)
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
        self.checkpoint(report)
        log.debug("belief: step %d place %d conf %.2f places %d", msg.step, state.current_place_id,
                  state.confidence, state.place_count)
        out: list[Message] = [update, state]
        every = self.config.grid_publish_every
        if every > 0 and self.belief.observations % every == 1 % every:
            grid = messages.occupancy_grid(self.belief)
            if grid is not None:
                out.append(grid.model_copy(update={"stamp_ns": msg.stamp_ns}))
        return out

    def checkpoint(self, report: core.StepReport) -> None:
        """Persist the step just made (nothing without a checkpoint directory); a failure is logged."""
        if self._dir is None:
            return
        try:
            checkpoint.save(self._dir, self.belief, map_seq=self.map_seq, state_seq=self.state_seq)
        except OSError:
            log.exception("belief: checkpoint to %s failed at step %d; the step is not persisted",
                          self._dir, self.belief.last_step)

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
