"""Recording a real exploration to MCAP, reading it back, and replaying it into a fresh belief."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import jsonschema
import pytest
from mcap.reader import make_reader

from evaluation import foxglove
from evaluation.record import RecordingWriter
from evaluation.recorded import RecordingReader
from schemas import REGISTRY
from schemas.belief import BeliefState, MapSnapshot, MapSnapshotRequest, MapUpdate, OccupancyGrid
from schemas.codec import decode, decode_body, encode
from schemas.health import Health
from schemas.mission import Mission
from schemas.motion import MoveResult, Twist
from schemas.perception import Observation
from schemas.planner import Decision, MoveTo
from schemas.simulator import LaserScan, Odometry, TruthState
from tests.conftest import REPO, client_bus, service_process

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(240)]

ON_THE_WIRE = (LaserScan, Odometry, TruthState, Twist, MoveResult, Observation, MapUpdate, BeliefState, OccupancyGrid,
               Decision, MoveTo, Mission, Health)
"""What a run without interventions publishes (queries and their replies are not samples)."""


def _cogmap(*args, env_state, timeout=170):
    return subprocess.run([sys.executable, "-m", "cli.main", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "COGMAP_STATE_DIR": str(env_state)})


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """A short real exploration of warehouse_mini with ``--record``: (report folder, metrics)."""
    tmp = tmp_path_factory.mktemp("recorded")
    out = tmp / "run"
    proc = _cogmap("explore", "--world", "warehouse_mini", "--max-steps", "12", "--out", str(out), "--json",
                   "--quiet", "--max-wall-s", "120", "--record", env_state=tmp / "state")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, json.loads(proc.stdout)


def test_the_recording_has_every_channel_with_its_counts_and_schemas(recorded_run):
    out, metrics = recorded_run
    path = out / "run.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, "a clean stop finishes the file"
        messages = [(summary.schemas.get(channel.schema_id), channel, message)
                    for _, channel, message in reader.iter_messages(log_time_order=False)]
    counts: dict[str, int] = {}
    for _, channel, _ in messages:
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert {summary.channels[i].topic: n for i, n in summary.statistics.channel_message_counts.items()} == counts

    raw = {c.topic: c for c in summary.channels.values() if c.message_encoding == "msgpack"}
    for cls in ON_THE_WIRE:
        keys = [k for k, c in raw.items() if c.metadata["schema"] == cls.SCHEMA]
        assert keys, f"no raw channel for {cls.SCHEMA}"
        for key in keys:
            assert raw[key].schema_id == 0
            assert raw[key].metadata["version"] == str(cls.VERSION)
            assert raw[key].metadata["encoding"] == f"application/msgpack;{cls.SCHEMA}/{cls.VERSION}"
    health_keys = {k for k, c in raw.items() if c.metadata["schema"] == Health.SCHEMA}
    assert health_keys == {f"cogmap/tb3/{s}/health/v1" for s in ("simulator", "perception", "belief", "planner",
                                                                  "motion")}
    for _, channel, message in messages:
        if channel.message_encoding == "msgpack":
            decode(message.data, channel.metadata["encoding"], REGISTRY[channel.metadata["schema"]])

    decisions = [decode_body(m.data, Decision) for _, c, m in messages if c.topic == Decision.key("tb3")]
    assert len({d.step for d in decisions}) == len(decisions), "the planner decides once per belief step"
    # a run the planner ends (complete) has exactly the harness's steps; one cut at --max-steps may
    # have one more decision, made while the harness was already stopping
    extra = len(decisions) - metrics["steps"]
    assert extra == 0 or (metrics["finished"] == "max_steps" and extra == 1), (len(decisions), metrics["finished"])

    for topic, schema_name in foxglove.TOPIC_SCHEMAS.items():
        assert counts.get(topic, 0) > 0, f"no messages on {topic}"
        of_topic = [(s, m) for s, c, m in messages if c.topic == topic]
        schema, _ = of_topic[0]
        assert (schema.name, schema.encoding) == (schema_name, "jsonschema")
        for _, message in (of_topic[0], of_topic[-1]):
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))
    assert counts[foxglove.TOPIC_SCAN] == counts[LaserScan.key("tb3")]
    assert counts[foxglove.TOPIC_POSE_TRUE] == counts[TruthState.key("tb3")]
    assert counts[foxglove.TOPIC_POSE_ODOM] == counts[Odometry.key("tb3")]
    assert counts[foxglove.TOPIC_POSE_BELIEVED] == counts[BeliefState.key("tb3")]
    assert counts[foxglove.TOPIC_PLACES] == counts[MapUpdate.key("tb3")]
    assert counts[foxglove.TOPIC_GRID] == counts[OccupancyGrid.key("tb3")]
    assert counts[foxglove.TOPIC_DECISIONS] == len(decisions)

    # log time is simulated time: non-decreasing in arrival order, ending at the run's simulated time
    log_times = [m.log_time for _, _, m in messages]
    assert log_times == sorted(log_times)
    assert log_times[-1] / 1e9 >= metrics["sim_time_s"] - 1e-6, "the recording covers the whole run"
    publish_times = [m.publish_time for _, _, m in messages]
    assert publish_times == sorted(publish_times)

    info = _cogmap("replay", "--info", str(path), "--json", env_state=out / "s")
    assert info.returncode == 0, info.stderr
    described = json.loads(info.stdout)
    assert {t: c["count"] for t, c in described["channels"].items()} == counts
    assert described["messages"] == len(messages) and not described["truncated"]
    assert described["schemas"]["planner.Decision/1"] == len(decisions)


def _answered_prefix(source, target):
    """Copy ``source`` up to its last ``MapUpdate``: an observation recorded as the run stopped may
    have had no answer recorded, and the replayed belief would then be one step ahead."""
    messages = [m for m in RecordingReader(source) if m.is_raw]
    last = max(i for i, m in enumerate(messages) if m.topic == MapUpdate.key("tb3"))
    writer = RecordingWriter(target, robot_id="tb3")
    for m in messages[: last + 1]:
        writer.write_raw(m.topic, m.data, m.metadata["encoding"], log_ns=m.log_time_ns, publish_ns=m.publish_time_ns)
    writer.close()
    graph = foxglove.PlaceGraph()
    for m in messages[: last + 1]:
        if m.topic == MapUpdate.key("tb3"):
            graph.apply(decode_body(m.data, MapUpdate))
    return graph


def test_replaying_observations_and_missions_into_a_fresh_belief_rebuilds_the_recorded_map(recorded_run, zrouter,
                                                                                            tmp_path):
    out, _ = recorded_run
    replayed = tmp_path / "answered.mcap"
    expected = _answered_prefix(out / "run.mcap", replayed)
    assert len(expected.places) > 5
    with service_process("services.belief", zrouter.endpoint), client_bus(zrouter.endpoint) as bus:
        deadline = time.monotonic() + 30
        while "belief" not in bus.alive_services() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert "belief" in bus.alive_services()
        proc = _cogmap("replay", str(replayed), "--speed", "0", "--connect", zrouter.endpoint,
                       "--keys", Observation.key("tb3"), "--keys", Mission.key("tb3"), env_state=tmp_path / "s")
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "replayed" in proc.stderr
        snapshot = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            snapshot = bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=2.0)
            if snapshot is not None and snapshot.seq >= expected.seq:
                break
            time.sleep(0.2)
    assert snapshot is not None and snapshot.seq == expected.seq
    places = {p.place_id: (p.x_m, p.y_m, p.visited, p.view_id) for p in snapshot.places}
    assert places == {p.place_id: (p.x_m, p.y_m, p.visited, p.view_id) for p in expected.places.values()}
    edges = sorted((e.from_place_id, e.action, e.to_place_id, e.probability, e.count) for e in snapshot.edges)
    assert edges == [(e.from_place_id, e.action, e.to_place_id, e.probability, e.count) for e in expected.edges()]


def _publish_scans(bus, count, period_s=0.01):
    sent = []
    scan = LaserScan(stamp_ns=0, tick=0, angle_min_rad=0.0, angle_increment_rad=0.1, range_min_m=0.1,
                     range_max_m=12.0, beam_count=4, ranges_m=bytes(16))
    for i in range(count):
        msg = scan.model_copy(update={"tick": i, "stamp_ns": i * 100_000_000})
        bus.publish(msg)
        sent.append(encode(msg)[0])
        time.sleep(period_s)
    return sent


def _flushed_messages(path):
    return sum(1 for m in RecordingReader(path) if m.is_raw) if path.exists() else 0


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_recorder_leaves_a_readable_file(zrouter, tmp_path, sig):
    path = tmp_path / "rec.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "cli.main", "record", str(path), "--connect", zrouter.endpoint,
                             "--raw-only"], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        with client_bus(zrouter.endpoint) as bus:
            deadline = time.monotonic() + 20
            sent: list[bytes] = []
            while not _flushed_messages(path):
                sent += _publish_scans(bus, 20)
                assert time.monotonic() < deadline, "the recorder flushed nothing"
            sent += _publish_scans(bus, 20)
            time.sleep(1.5)  # at least one more flush period
            proc.send_signal(sig)
            proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    reader = RecordingReader(path)
    got = [m.data for m in reader if m.topic == LaserScan.key("tb3")]
    assert got, "nothing survived"
    assert got == sent[sent.index(got[0]): sent.index(got[0]) + len(got)], "a contiguous run of what was sent"
    assert [m.log_time_ns for m in RecordingReader(path)] == sorted(m.log_time_ns for m in RecordingReader(path))
    if sig == signal.SIGKILL:
        assert reader.truncated
    else:
        assert not reader.truncated and got[-1] == sent[-1]
        with open(path, "rb") as f:
            assert make_reader(f).get_summary() is not None
