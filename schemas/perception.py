"""Messages the perception service publishes or serves: observations and view look-ups."""

from __future__ import annotations

from pydantic import Field, model_validator

from schemas.base import Frozen, Image, Message, Pose2D
from schemas.limits import MAX_COUNT, MAX_PLACES, MAX_RANGE_M, Count, Metres, OptionalId, Radians
from schemas.motion import MoveResult
from schemas.simulator import LaserScan


class Observation(Message):
    """What the robot perceives after a move (or at the start): a view id and free sectors.

    ``sector_free_m[k]`` is the free distance along belief action sector ``k`` (world/believed
    sectors: sector k covers yaw ``[k, k+1) * 2*pi/n`` in the odometry frame). ``move`` is the
    ``MoveResult`` that led here (None at the start), copied so the belief sees one ordered stream.
    ``scan`` is the lidar sweep the sectors were computed from (robot frame, taken at ``odom``), so
    the belief can predict what each place would reveal.

    Change log:
        v1: ``scan`` added (optional, default None).
        v1 (rev 1): ``mission_id`` (optional, default -1; a rev-0 payload still decodes).
    """

    SERVICE = "perception"
    TOPIC = "observation"

    step: Count
    view_id: int = Field(ge=-1, le=MAX_COUNT, description="-1 when the cameras gave nothing usable.")
    match_score: float = Field(ge=-1, le=1)
    is_new_view: bool
    view_count: Count
    sector_free_m: list[float] = Field(min_length=1, max_length=360)
    odom: Pose2D
    heading_offset_rad: Radians = 0.0
    move: MoveResult | None = None
    tick: Count
    scan: LaserScan | None = None
    mission_id: int = Field(default=-1, ge=-1, le=MAX_COUNT,
                            description="The mission this observation was taken under, -1 if unknown.")

    @model_validator(mode="after")
    def _check(self) -> Observation:
        if any(not 0 <= d <= MAX_RANGE_M for d in self.sector_free_m):
            raise ValueError(f"sector_free_m must be within [0, {MAX_RANGE_M:g}] m")
        return self


class ViewQuery(Message):
    """Ask perception (queryable) which places an image shows (goal given as a picture).

    The image is a front camera image of the rig (any size: projected with the intrinsics of a
    rig camera of that size, else a pinhole of the configured field of view), a panorama made of
    the rig's images side by side in order of decreasing mount yaw (``cogmap sim camera --view
    panorama``), or a 360-degree panorama in the format perception stores (at least three times
    wider than high); its heading is unknown.

    ``at_step`` and ``at_place_id`` / ``at_x_m`` / ``at_y_m`` are the asker's ``BeliefState``
    (its step; its place, -1 when not localised; its believed position): perception files them on
    that step's look before it matches, so the answer does not depend on whether the same
    ``BeliefState`` reached perception before the query did (same seed, same run).

    Change log: rev 1 added ``at_step``, ``at_place_id``, ``at_x_m``, ``at_y_m`` (defaults: no
    asker's state, the look log as it is).
    """

    SERVICE = "perception"
    TOPIC = "view_query"

    image: Image
    at_step: OptionalId = Field(default=-1, description="The asker's belief step, -1: none.")
    at_place_id: OptionalId = Field(default=-1, description="The belief's place at that step, -1 when not localised.")
    at_x_m: Metres = 0.0
    at_y_m: Metres = 0.0


class LookCandidate(Frozen):
    """A place a goal picture may show: its best look, how well it matches, and how likely it is the place.

    ``probability`` is calibrated (``cogmap bench recognition``): the chance that the look was
    taken within 1 m of where the picture was.
    """

    place_id: int = Field(ge=-1, description="The belief's place at the look, -1 if unknown.")
    view_id: int = Field(ge=-1)
    step: int = Field(ge=0, description="The observation step of the look.")
    score: float = Field(ge=-1, le=1, description="Colour SSIM at the best heading.")
    gap: float = Field(ge=-2, le=2, description="Score minus the best score of a look 2 m or more away.")
    probability: float = Field(ge=0, le=1)


class ViewMatch(Message):
    """Reply to ``ViewQuery``: ``view_id`` -1 means no stored view matches above the threshold.

    ``candidates`` are the places the picture may show, best score first (one per place, from
    every look perception took, ``services/perception/looks.py``); ``here`` compares the picture
    with the latest look (the robot's current panorama, observation ``here.step``), so a planner at
    a candidate verifies it with a fresh look.

    Change log:
        v1 (rev 1): ``candidates``, ``here``, ``look_count`` and ``picture`` (optional; a rev-0
        payload still decodes).
    """

    SERVICE = "perception"
    TOPIC = "view_match"

    view_id: int = Field(ge=-1, le=MAX_COUNT)
    match_score: float = Field(ge=-1, le=1)
    view_count: Count
    candidates: list[LookCandidate] = Field(default_factory=list, max_length=32)
    here: LookCandidate | None = None
    look_count: Count = 0
    picture: str = Field(default="", max_length=16, description="front, panorama or empty (not understood).")


class ViewDigestRequest(Message):
    """Ask perception (queryable ``perception/view_digest``) for the identity of every stored view."""

    SERVICE = "perception"
    TOPIC = "view_digest"


class ViewDigest(Frozen):
    """One stored view: its id and the SHA-256 of its data (panorama and range profile bytes)."""

    view_id: Count
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")


class ViewDigests(Message):
    """Reply to ``ViewDigestRequest``: every stored view by id, with a digest of its data.

    A restarted perception that lost a view, or one that re-learned a different image under the same
    id, shows here (``cogmap bench chaos`` compares them before and after each kill).
    """

    SERVICE = "perception"
    TOPIC = "view_digests"

    views: list[ViewDigest] = Field(default_factory=list, max_length=MAX_PLACES)
