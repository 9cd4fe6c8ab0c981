"""The fleet simulator's lanes (``services.simulator.adapter.FleetLane``): one clock, parking, cameras."""

from __future__ import annotations

from schemas.mission import Mission, MissionKind
from schemas.motion import Twist
from schemas.planner import Decision, PlannerMode
from schemas.simulator import CameraRequest, LaserScan
from services.simulator.adapter import FLEET_SPEC, build
from services.simulator.config import SimulatorConfig
from tests.fakes import FakeBus


def fleet(count: int = 2):
    config = SimulatorConfig(world="warehouse_mini", ceiling_enabled=False,
                             fleet=[{"robot_id": f"r{i}", "start_index": i} for i in range(count)])
    bus = FakeBus("r0")
    spec, first = build(config, bus)
    lanes = {"r0": first, **{lane.robot_id: lane.handler for lane in first.lanes()}}
    return spec, lanes, bus


def ticks(messages) -> list[int]:
    return [m.tick for m in messages if isinstance(m, LaserScan)]


def test_one_lane_per_robot_each_at_its_start() -> None:
    spec, lanes, _ = fleet(3)
    assert spec is FLEET_SPEC and set(lanes) == {"r0", "r1", "r2"}
    assert lanes["r1"].lanes() == []  # only the first robot's lane starts the others
    poses = {rid: lane.sim.true_pose for rid, lane in lanes.items()}
    assert len({p[:2] for p in poses.values()}) == 3


def test_the_tick_completes_when_every_robot_has_driven_and_publishes_every_robot() -> None:
    _, lanes, bus = fleet(2)
    assert ticks(lanes["r0"].on_start()) == [0]
    assert list(lanes["r0"].handle(Twist(tick=0, v_mps=0.2, w_radps=0.0))) == []
    assert ticks(lanes["r1"].handle(Twist(tick=0, v_mps=0.1, w_radps=0.0))) == [1]  # r1's own tick 1
    assert ticks(bus.published) == [1]  # and r0's, on r0's bus
    assert lanes["r0"].sim.tick == lanes["r1"].sim.tick == 1


def test_a_robot_whose_planner_is_done_no_longer_holds_the_clock() -> None:
    _, lanes, _ = fleet(2)
    lanes["r0"].handle(Twist(tick=0, v_mps=0.2, w_radps=0.0))
    done = Decision(step=3, mode=PlannerMode.EXPLORE, action=-1, target_place_id=-1, goal_id=-1, latency_ms=1.0,
                    done=True)
    assert ticks(lanes["r1"].handle(done)) == [1]  # parking r1 completed tick 0
    assert ticks(lanes["r0"].handle(Twist(tick=1, v_mps=0.2, w_radps=0.0))) == [2]
    lanes["r1"].handle(Mission(mission_id=7, kind=MissionKind.EXPLORE))  # a new mission: r1 holds it again
    assert list(lanes["r0"].handle(Twist(tick=2, v_mps=0.2, w_radps=0.0))) == []
    lanes["r1"].handle(Mission(mission_id=8, kind=MissionKind.STOP))
    assert lanes["r0"].sim.tick == 3


def test_each_lane_serves_its_own_robots_cameras() -> None:
    _, lanes, _ = fleet(2)
    a = lanes["r0"].serve(CameraRequest())
    b = lanes["r1"].serve(CameraRequest())
    assert a.cameras[0].image.data != b.cameras[0].image.data


def test_a_stop_during_a_move_parks_the_robot_when_the_move_ends() -> None:
    from schemas.base import Pose2D
    from schemas.motion import MoveResult, MoveStatus

    _, lanes, _ = fleet(2)
    lanes["r1"].handle(Decision(step=4, mode=PlannerMode.EXPLORE, action=2, target_place_id=3, goal_id=9,
                                latency_ms=1.0))
    lanes["r1"].handle(Mission(mission_id=5, kind=MissionKind.STOP))
    lanes["r0"].handle(Twist(tick=0, v_mps=0.2, w_radps=0.0))
    assert lanes["r0"].sim.tick == 0  # r1 is still driving its move: the world waits for it
    result = MoveResult(goal_id=9, status=MoveStatus.REACHED, action=2, target_place_id=3,
                        start_odom=Pose2D(x_m=0.0, y_m=0.0), final_odom=Pose2D(x_m=0.0, y_m=0.0), believed_dx_m=0.0,
                        believed_dy_m=0.0, believed_dyaw_rad=0.0, distance_m=0.0, duration_s=0.0, tick=0)
    assert ticks(lanes["r1"].handle(result)) == [1]  # the move ended: parked, tick 0 completes
