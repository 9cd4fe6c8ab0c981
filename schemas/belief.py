"""Messages the belief service publishes or serves: map deltas, snapshots, belief state."""

from __future__ import annotations

from pydantic import Field, model_validator

from schemas.base import Frozen, Message, Pose2D
from schemas.limits import MAX_COUNT, MAX_NOVELTY_M2, MAX_PLACES, Count, Metres, OptionalId


class PlaceInfo(Frozen):
    """One place of the cognitive map (believed frame)."""

    place_id: Count
    x_m: Metres
    y_m: Metres
    visited: bool
    view_id: int = Field(ge=-1, le=MAX_COUNT, description="Most likely view id, -1 for none (hypothetical place).")
    view_confidence: float = Field(default=0.0, ge=0, le=1)
    novelty_m2: float | None = Field(
        default=None, ge=0, le=MAX_NOVELTY_M2,
        description="Expected novelty: unknown area (m²) the lidar would see from here; None when the belief "
                    "has no lidar sweep to estimate it from (then only views are novel).")


class EdgeInfo(Frozen):
    """Learned transition probability P(to | from, action); ``to_place_id`` -1 means BLOCKED."""

    from_place_id: Count
    action: int = Field(ge=0, le=63)
    to_place_id: OptionalId
    probability: float = Field(ge=0, le=1)
    count: float = Field(ge=0, le=1e9)


class MapUpdate(Message):
    """A delta of the map: places and (place, action) rows that changed since ``seq - 1``.

    ``edges`` holds the complete new distribution of every changed (from_place_id, action) row.
    A consumer that misses a ``seq`` asks for a ``MapSnapshot``.
    """

    SERVICE = "belief"
    TOPIC = "map"

    seq: Count
    places: list[PlaceInfo] = Field(default_factory=list, max_length=MAX_PLACES)
    edges: list[EdgeInfo] = Field(default_factory=list, max_length=MAX_PLACES)
    action_count: int = Field(gt=0, le=64)


class MapSnapshotRequest(Message):
    """Ask the belief (queryable ``belief/map_snapshot``) for the whole map."""

    SERVICE = "belief"
    TOPIC = "map_snapshot"


class MapSnapshot(Message):
    """The whole map at ``seq``, and the geometry the planner needs to reason about it."""

    SERVICE = "belief"
    TOPIC = "map_full"

    seq: Count
    places: list[PlaceInfo] = Field(max_length=MAX_PLACES)
    edges: list[EdgeInfo] = Field(max_length=MAX_PLACES)
    action_count: int = Field(gt=0, le=64)
    influence_radius_m: float = Field(gt=0, le=100)
    step_m: float = Field(gt=0, le=100)


class PlaceProbability(Frozen):
    """One entry of the posterior over places."""

    place_id: Count
    probability: float = Field(ge=0, le=1)


class BeliefState(Message):
    """Where the belief thinks the robot is, and how sure it is.

    Change log:
        v1 (rev 1): ``move_goal_id``, ``mission_id`` (optional; a rev-0 payload still decodes). The planner
        decides on a state that answers its last move, or on the first look of a new mission.
    """

    SERVICE = "belief"
    TOPIC = "state"

    seq: Count
    step: Count
    map_seq: Count
    current_place_id: OptionalId
    top_places: list[PlaceProbability] = Field(default_factory=list, max_length=32)
    confidence: float = Field(ge=0, le=1)
    entropy_nats: float = Field(ge=0, le=1000)
    believed: Pose2D
    localised: bool
    place_count: Count
    view_count: Count
    learning_frozen: bool = False
    move_goal_id: OptionalId = Field(default=-1, description="The goal of the move that led to this state "
                                     "(the observation's MoveResult), -1 for a look without a move.")
    mission_id: OptionalId = Field(default=-1, description="The mission the observation was taken under, "
                                   "-1 if unknown.")


class GridRequest(Message):
    """Ask the belief (queryable ``belief/grid_request``) for its occupancy grid now."""

    SERVICE = "belief"
    TOPIC = "grid_request"


class OccupancyGrid(Message):
    """What the belief's lidar has seen (believed frame), cropped to the seen cells.

    ``data`` holds one int8 per cell, row-major starting at the cell whose lower-left corner is
    ``(origin_x_m, origin_y_m)``, lowest y first (as ROS ``nav_msgs/OccupancyGrid``): -1 unknown,
    0 free, 100 occupied. Published every few steps (throttled) and served on ``grid_request``.
    """

    SERVICE = "belief"
    TOPIC = "grid"

    step: Count
    origin_x_m: Metres
    origin_y_m: Metres
    cell_m: float = Field(gt=0, le=100)
    width_cells: int = Field(ge=0, le=20_000)
    height_cells: int = Field(ge=0, le=20_000)
    data: bytes = Field(max_length=64_000_000)

    @model_validator(mode="after")
    def _size(self) -> OccupancyGrid:
        if len(self.data) != self.width_cells * self.height_cells:
            raise ValueError(f"data has {len(self.data)} bytes, expected {self.width_cells} x {self.height_cells}")
        return self
