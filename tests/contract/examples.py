"""One hand-written example of every wire message, the source of the golden payloads.

Regenerate the golden files after a deliberate schema change with
``python -m tests.contract.examples --write`` (and bump VERSION if the change is breaking).
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

from schemas import REGISTRY
from schemas.base import Image, Message, Point2D, Pose2D
from schemas.belief import (
    BeliefState,
    EdgeInfo,
    GridRequest,
    MapSnapshot,
    MapSnapshotRequest,
    MapUpdate,
    OccupancyGrid,
    PlaceInfo,
    PlaceProbability,
)
from schemas.codec import encode
from schemas.health import Health
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus, Twist
from schemas.perception import (
    LookCandidate,
    Observation,
    ViewDigest,
    ViewDigestRequest,
    ViewDigests,
    ViewMatch,
    ViewQuery,
)
from schemas.planner import (
    CandidateTerms,
    Decision,
    DecisionDiagnostics,
    DecisionStage,
    Intent,
    MoveTo,
    PlannerMode,
)
from schemas.simulator import (
    CameraExtrinsics,
    CameraFrames,
    CameraImage,
    CameraIntrinsics,
    CameraRequest,
    LaserScan,
    Odometry,
    SimCommand,
    TruthState,
)

GOLDEN_DIR = Path(__file__).parent / "golden"

_IMG = Image(width_px=4, height_px=2, encoding="bgr8", data=bytes(range(24)))
_RESULT = MoveResult(
    stamp_ns=5_000_000_000, goal_id=3, status=MoveStatus.REACHED, action=2, target_place_id=7,
    start_odom=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0), final_odom=Pose2D(x_m=0.5, y_m=0.4, yaw_rad=0.7),
    believed_dx_m=0.5, believed_dy_m=0.4, believed_dyaw_rad=0.7, distance_m=0.66, duration_s=3.2, tick=32,
)
_PLACES = [PlaceInfo(place_id=0, x_m=0.0, y_m=0.0, visited=True, view_id=0, view_confidence=0.9, novelty_m2=0.0),
           PlaceInfo(place_id=1, x_m=0.65, y_m=0.0, visited=False, view_id=-1, novelty_m2=12.5)]
_EDGES = [EdgeInfo(from_place_id=0, action=0, to_place_id=1, probability=0.8, count=5.0),
          EdgeInfo(from_place_id=0, action=0, to_place_id=-1, probability=0.2, count=1.25)]

_SCAN = LaserScan(stamp_ns=100_000_000, tick=1, angle_min_rad=0.0, angle_increment_rad=1.5707963,
                  range_min_m=0.12, range_max_m=12.0, beam_count=4, ranges_m=struct.pack("<4f", 1.0, 2.5, 12.0, 0.0))

EXAMPLES: dict[type[Message], Message] = {
    LaserScan: _SCAN,
    Odometry: Odometry(stamp_ns=100_000_000, tick=1, odom_x_m=0.026, odom_y_m=0.0, odom_yaw_rad=0.01,
                       v_mps=0.26, w_radps=0.1),
    CameraRequest: CameraRequest(stamp_ns=0),
    CameraFrames: CameraFrames(stamp_ns=100_000_000, tick=1, cameras=[CameraImage(
        camera_name="front", image=_IMG, intrinsics=CameraIntrinsics(fx_px=1.3, fy_px=1.3, cx_px=2.0, cy_px=1.0),
        extrinsics=CameraExtrinsics(x_m=0.0, y_m=0.0, z_m=0.25, yaw_rad=0.0), hfov_rad=2.0)]),
    TruthState: TruthState(stamp_ns=100_000_000, tick=1, sim_time_s=0.1, true_x_m=1.0, true_y_m=2.0,
                           true_yaw_rad=0.5, distance_m=0.026, covered_m2=40.5, coverage_fraction=0.17,
                           free_area_m2=237.5, contacts=0, start_x_m=0.5,
                           start_y_m=1.5, start_yaw_rad=0.25, reachable_area_m2=227.25, coverage_ceiling=0.995,
                           interventions=1, robot_collisions=1, robot_contacts=3, team_covered_m2=60.25,
                           team_coverage_fraction=0.26, overlap_m2=8.5),
    SimCommand: SimCommand(command_id=1, kind="teleport", true_x_m=1.0, true_y_m=2.0, true_yaw_rad=0.0),
    Twist: Twist(stamp_ns=100_000_000, tick=1, v_mps=0.2, w_radps=-0.3),
    MoveResult: _RESULT,
    MoveTo: MoveTo(goal_id=3, waypoints=[Point2D(x_m=0.5, y_m=0.4)], believed_start=Pose2D(x_m=0.0, y_m=0.0),
                   tolerance_m=0.15, timeout_s=60.0, action=2, target_place_id=7),
    Decision: Decision(step=4, mode=PlannerMode.EXPLORE, action=2, target_place_id=7, goal_id=3,
                       candidates=[CandidateTerms(action=2, target_place_id=7, info_gain=1.2, utility=0.0,
                                                  collision_cost=0.1, visits=12, value=1.1, probability=0.9)],
                       latency_ms=3.5, believed_pose=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0),
                       diagnostics=DecisionDiagnostics(stage=DecisionStage.EXPLORE_PATH, goal_place_id=9,
                                                       path_steps=3.0, path_length_m=1.9, info_gain_nats=4.2,
                                                       step_cost_nats=2.1, value_nats=2.1)),
    Observation: Observation(stamp_ns=5_000_000_000, step=4, view_id=2, match_score=0.83, is_new_view=False,
                             view_count=3, sector_free_m=[1.0] * 12, odom=Pose2D(x_m=0.5, y_m=0.4, yaw_rad=0.7),
                             heading_offset_rad=0.02, move=_RESULT, tick=32, scan=_SCAN, mission_id=1),
    ViewQuery: ViewQuery(image=_IMG, at_step=4, at_place_id=7, at_x_m=0.5, at_y_m=-1.25),
    ViewMatch: ViewMatch(view_id=2, match_score=0.91, view_count=3,
                         candidates=[LookCandidate(place_id=4, view_id=2, step=17, score=0.88, gap=0.12,
                                                   probability=0.93),
                                     LookCandidate(place_id=9, view_id=5, step=40, score=0.76, gap=-0.12,
                                                   probability=0.05)],
                         here=LookCandidate(place_id=4, view_id=2, step=52, score=0.86, gap=0.10, probability=0.9),
                         look_count=53, picture="front"),
    ViewDigestRequest: ViewDigestRequest(),
    ViewDigests: ViewDigests(views=[ViewDigest(view_id=0, sha256="0" * 63 + "1"),
                                    ViewDigest(view_id=1, sha256="ab" * 32)]),
    MapUpdate: MapUpdate(seq=9, places=_PLACES, edges=_EDGES, action_count=13),
    MapSnapshotRequest: MapSnapshotRequest(),
    GridRequest: GridRequest(),
    OccupancyGrid: OccupancyGrid(step=7, origin_x_m=-1.0, origin_y_m=-0.6, cell_m=0.2, width_cells=3,
                                 height_cells=2, data=bytes([255, 0, 100, 0, 0, 255])),
    MapSnapshot: MapSnapshot(seq=9, places=_PLACES, edges=_EDGES, action_count=13, influence_radius_m=0.5,
                             step_m=0.65),
    BeliefState: BeliefState(seq=9, step=4, map_seq=9, current_place_id=0,
                             top_places=[PlaceProbability(place_id=0, probability=0.97)], confidence=0.97,
                             entropy_nats=0.15, believed=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.7), localised=True,
                             place_count=2, view_count=3, move_goal_id=3, mission_id=1),
    Intent: Intent(stamp_ns=3_200_000_000, robot_id="r1", step=4, pose=Pose2D(x_m=1.5, y_m=-2.0, yaw_rad=0.3),
                   target=Point2D(x_m=4.0, y_m=-2.5)),
    Mission: Mission(mission_id=1, kind=MissionKind.REACH, goal_view_id=2, preference_weight=5.0),
    Health: Health(service="planner", pid=1234, uptime_s=12.5, handled=40, published=80, rejected_total=1,
                   rejected={"cogmap/tb3/belief/state/v1|decode": 1}, dropped=0, handler_errors=0,
                   inbox_depth=0, handle_ms_p50=2.0, handle_ms_max=9.5, handle_ms_p99=8.0, rss_peak_mb=96.5,
                   subscribes=["belief.BeliefState", "belief.MapUpdate"], publishes=["planner.Decision"],
                   serves=[], slow_handlers=1),
}


def golden_path(cls: type[Message]) -> Path:
    """Where the golden payload of ``cls`` lives."""
    return GOLDEN_DIR / f"{cls.SCHEMA}.v{cls.VERSION}.msgpack"


def write_golden() -> None:
    """Write every example's payload to its golden file."""
    GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    missing = set(REGISTRY.values()) - set(EXAMPLES)
    if missing:
        raise SystemExit(f"no example for {sorted(c.SCHEMA for c in missing)}")
    for cls, msg in EXAMPLES.items():
        golden_path(cls).write_bytes(encode(msg)[0])


if __name__ == "__main__":
    if "--write" in sys.argv:
        write_golden()
