"""The pure conversion of cogmap messages to Foxglove messages, from the golden examples."""

import base64
import json
import math
import struct

import jsonschema
import pytest

from evaluation import foxglove
from schemas.base import Pose2D
from schemas.belief import BeliefState, EdgeInfo, MapUpdate, OccupancyGrid, PlaceInfo
from schemas.planner import Decision
from schemas.simulator import LaserScan, Odometry, TruthState
from tests.contract.examples import EXAMPLES

STAMP = 1_500_000_000


def _run_examples():
    """Every example through one converter, in the order of a run; the Foxglove messages by topic."""
    converter = foxglove.FoxgloveConverter()
    by_topic: dict[str, list[foxglove.FoxgloveMessage]] = {}
    for cls in (Odometry, TruthState, LaserScan, *[c for c in EXAMPLES if c not in (Odometry, TruthState, LaserScan)]):
        for out in converter.convert(EXAMPLES[cls], stamp_ns=STAMP):
            by_topic.setdefault(out.topic, []).append(out)
    return converter, by_topic


def test_every_foxglove_channel_is_built_from_the_examples_and_valid_against_its_schema():
    _, by_topic = _run_examples()
    assert set(by_topic) == set(foxglove.TOPIC_SCHEMAS)
    for topic, messages in by_topic.items():
        for msg in messages:
            assert msg.schema == foxglove.TOPIC_SCHEMAS[topic]
            schema = json.loads(foxglove.schema_bytes(msg.schema))
            jsonschema.Draft202012Validator.check_schema(schema)
            jsonschema.validate(json.loads(foxglove.encode_json(msg.payload)), schema,
                                cls=jsonschema.Draft202012Validator)
            assert msg.payload.get("timestamp", {"sec": 1, "nsec": 500_000_000}) == {"sec": 1, "nsec": 500_000_000}


def test_a_payload_that_breaks_its_schema_is_caught():
    schema = foxglove.SCHEMAS["foxglove.Log"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"level": 9, "message": "x"}, schema)


def test_the_scan_keeps_every_beam_and_its_angles():
    scan = EXAMPLES[LaserScan]
    out = foxglove.laser_scan(scan, stamp_ns=STAMP)
    assert out["ranges"] == [1.0, 2.5, 12.0, 0.0]
    assert out["start_angle"] == 0.0
    assert out["end_angle"] == pytest.approx(3 * scan.angle_increment_rad)
    assert out["frame_id"] == foxglove.BASE_ODOM


def test_frames_world_odom_and_believed_start_at_the_true_start_pose():
    converter, by_topic = _run_examples()
    truth, odom = EXAMPLES[TruthState], EXAMPLES[Odometry]
    expected = foxglove.compose((truth.true_x_m, truth.true_y_m, truth.true_yaw_rad),
                                foxglove.invert((odom.odom_x_m, odom.odom_y_m, odom.odom_yaw_rad)))
    assert converter.start == pytest.approx(expected)
    pairs = {(m.payload["parent_frame_id"], m.payload["child_frame_id"]): m.payload
             for m in by_topic[foxglove.TOPIC_TF]}
    assert set(pairs) == {("world", "odom"), ("odom", "believed"), ("odom", "base_link"), ("world", "base_true"),
                          ("believed", "base_believed")}
    world_odom = pairs[("world", "odom")]
    assert (world_odom["translation"]["x"], world_odom["translation"]["y"]) == pytest.approx(expected[:2])
    assert 2 * math.atan2(world_odom["rotation"]["z"], world_odom["rotation"]["w"]) == pytest.approx(expected[2])
    assert pairs[("odom", "believed")]["translation"] == {"x": 0.0, "y": 0.0, "z": 0.0}
    assert pairs[("odom", "believed")]["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    # the robot by odometry, composed with world -> odom, is the true robot
    base = pairs[("odom", "base_link")]["translation"]
    through_odom = foxglove.compose(expected, (base["x"], base["y"], odom.odom_yaw_rad))
    assert through_odom == pytest.approx((truth.true_x_m, truth.true_y_m, truth.true_yaw_rad))
    poses = {m.topic: m.payload["frame_id"] for t in (foxglove.TOPIC_POSE_TRUE, foxglove.TOPIC_POSE_ODOM,
                                                        foxglove.TOPIC_POSE_BELIEVED) for m in by_topic[t]}
    assert poses == {foxglove.TOPIC_POSE_TRUE: "world", foxglove.TOPIC_POSE_ODOM: "odom",
                     foxglove.TOPIC_POSE_BELIEVED: "believed"}


def test_no_world_frame_until_truth_and_odometry_of_one_tick_are_seen():
    converter = foxglove.FoxgloveConverter()
    truth = EXAMPLES[TruthState]
    out = converter.convert(truth, stamp_ns=STAMP)
    assert converter.start is None
    assert all(m.payload.get("child_frame_id") != "odom" for m in out)
    # without truth, the believed frame still hangs from odom
    frames = {(m.payload["parent_frame_id"], m.payload["child_frame_id"])
              for m in converter.convert(EXAMPLES[BeliefState], stamp_ns=STAMP) if m.topic == foxglove.TOPIC_TF}
    assert frames == {("odom", "believed"), ("believed", "base_believed")}
    converter.convert(EXAMPLES[Odometry].model_copy(update={"tick": truth.tick + 1}), stamp_ns=STAMP)
    converter.convert(truth.model_copy(update={"tick": truth.tick + 1}), stamp_ns=STAMP)
    assert converter.start is not None


def test_compose_and_invert_are_inverse():
    a = (1.0, -2.0, 2.5)
    assert foxglove.compose(a, foxglove.invert(a)) == pytest.approx((0.0, 0.0, 0.0))
    assert foxglove.compose(foxglove.invert(a), a) == pytest.approx((0.0, 0.0, 0.0))


def test_the_grid_keeps_the_cells_lowest_row_first():
    msg = EXAMPLES[OccupancyGrid]
    out = foxglove.grid(msg, stamp_ns=STAMP)
    cells = struct.unpack(f"<{len(msg.data)}b", base64.b64decode(out["data"]))
    assert cells == (-1, 0, 100, 0, 0, -1)
    assert out["column_count"] == msg.width_cells and out["row_stride"] == msg.width_cells
    assert out["pose"]["position"] == {"x": msg.origin_x_m, "y": msg.origin_y_m, "z": 0.0}
    assert out["fields"] == [{"name": "occupancy", "offset": 0, "type": foxglove.INT8}]
    assert out["frame_id"] == foxglove.BELIEVED


def test_the_place_graph_scene_colours_places_by_view_and_shades_edges():
    graph = foxglove.PlaceGraph()
    graph.apply(EXAMPLES[MapUpdate])
    scene = foxglove.place_scene(graph, stamp_ns=STAMP)
    (entity,) = scene["entities"]
    assert entity["frame_id"] == "believed" and entity["id"] == "place_graph"
    visited, hypothetical = entity["spheres"]
    assert (visited["color"]["r"], visited["color"]["g"], visited["color"]["b"]) == pytest.approx(foxglove.view_rgb(0))
    assert hypothetical["size"]["x"] < visited["size"]["x"]
    (line,) = entity["lines"]
    assert line["type"] == foxglove.LINE_LIST
    assert [(p["x"], p["y"]) for p in line["points"]] == [(0.0, 0.0), (0.65, 0.0)]
    assert line["colors"][0]["a"] == pytest.approx(0.35 + 0.65 * 0.8)


def test_the_place_graph_replaces_whole_rows_and_places():
    graph = foxglove.PlaceGraph()
    graph.apply(EXAMPLES[MapUpdate])
    graph.apply(MapUpdate(seq=10, places=[PlaceInfo(place_id=1, x_m=0.7, y_m=0.1, visited=True, view_id=3)],
                          edges=[EdgeInfo(from_place_id=0, action=0, to_place_id=1, probability=1.0, count=9.0)],
                          action_count=13))
    assert graph.seq == 10
    assert graph.places[1].visited and graph.places[1].x_m == 0.7
    assert [(e.to_place_id, e.probability) for e in graph.edges()] == [(1, 1.0)]
    assert graph.links() == {(0, 1): 1.0}


def test_a_decision_log_names_its_efe_terms():
    decision = EXAMPLES[Decision]
    out = foxglove.decision_log(decision, stamp_ns=STAMP)
    assert out["level"] == foxglove.LOG_INFO and out["name"] == "planner"
    assert "step 4 explore: action 2 -> place 7 (goal 3)" in out["message"]
    assert "value 1.100, first move: info 1.200, utility 0.000, collision 0.100" in out["message"]
    # a tree search's value is not the sum of the first move's terms: the log must not say it is
    deep = decision.model_copy(update={"candidates": [decision.candidates[0].model_copy(update={"value": 24.4})]})
    assert " = " not in foxglove.decision_log(deep, stamp_ns=STAMP)["message"]
    done = decision.model_copy(update={"done": True, "reason": "nothing left", "believed_pose": Pose2D(x_m=0, y_m=0)})
    assert "(done); nothing left" in foxglove.decision_log(done, stamp_ns=STAMP)["message"]
