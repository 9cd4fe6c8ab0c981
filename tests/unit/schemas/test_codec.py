import math
import struct

import msgpack
import pytest

from schemas.base import ArrayData
from schemas.codec import DecodeError, SchemaMismatch, decode, decode_any, encode, parse_encoding
from schemas.keys import alive_key, key_for
from schemas.motion import Twist
from schemas.simulator import LaserScan, Odometry
from tests.contract.examples import EXAMPLES


def test_key_is_built_from_class_and_robot():
    assert key_for(Twist, "tb3") == "cogmap/tb3/motion/cmd_vel/v1"
    assert Odometry.key("r2") == "cogmap/r2/sim/odom/v1"
    assert alive_key("tb3", "planner") == "cogmap/tb3/alive/planner"


@pytest.mark.parametrize("robot", ["", "TB3", "a/b", "a b", "-x"])
def test_bad_robot_id_is_refused(robot):
    with pytest.raises(ValueError, match="robot_id"):
        key_for(Twist, robot)


def test_nan_and_infinity_are_rejected():
    with pytest.raises(ValueError):
        Twist(tick=0, v_mps=math.nan, w_radps=0.0)
    with pytest.raises(ValueError):
        Twist(tick=0, v_mps=0.0, w_radps=math.inf)


def test_unknown_field_is_rejected():
    payload = msgpack.packb({**EXAMPLES[Twist].model_dump(), "speed": 1.0})
    with pytest.raises(DecodeError):
        decode(payload, "application/msgpack;motion.Twist/1", Twist)


def test_nan_inside_a_float_array_is_rejected():
    with pytest.raises(ValueError, match="NaN"):
        ArrayData(dtype="float32", shape=(2,), data=struct.pack("<2f", 1.0, math.nan))
    with pytest.raises(ValueError, match="bytes"):
        ArrayData(dtype="float32", shape=(3,), data=b"\0" * 8)


def test_scan_byte_length_must_match_beam_count():
    good = EXAMPLES[LaserScan]
    with pytest.raises(ValueError, match="ranges_m"):
        LaserScan(**{**good.model_dump(), "beam_count": 5})


def test_schema_mismatch_is_a_typed_error():
    payload, _ = encode(EXAMPLES[Twist])
    with pytest.raises(SchemaMismatch):
        decode(payload, "application/msgpack;motion.Twist/2", Twist)
    with pytest.raises(SchemaMismatch):
        decode(payload, "application/msgpack;sim.Odometry/1", Twist)
    with pytest.raises(SchemaMismatch):
        decode(payload, "application/json", Twist)


@pytest.mark.parametrize("payload", [b"", b"\xc1\xc1garbage", msgpack.packb([1, 2]), msgpack.packb({"tick": "x"}),
                                     msgpack.packb({"tick": 0}) + b"trailing"])
def test_garbage_is_a_decode_error(payload):
    with pytest.raises(DecodeError):
        decode(payload, "application/msgpack;motion.Twist/1", Twist)


def test_decode_any_uses_the_encoding():
    payload, encoding = encode(EXAMPLES[Odometry])
    assert decode_any(payload, encoding) == EXAMPLES[Odometry]
    assert parse_encoding(encoding) == ("sim.Odometry", 1)
    with pytest.raises(SchemaMismatch):
        decode_any(payload, "application/msgpack;nope.Nothing/1")


def test_messages_are_frozen():
    msg = EXAMPLES[Twist]
    with pytest.raises(ValueError):
        msg.v_mps = 1.0
