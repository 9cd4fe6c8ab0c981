"""Recording to MCAP and replaying it, over the fake bus (no zenoh)."""

import shutil

import pytest
from mcap.reader import make_reader

from evaluation import foxglove
from evaluation.errors import RecordingError
from evaluation.record import Recorder, RecordingWriter, free_path
from evaluation.record import main as record_main
from evaluation.recorded import RecordingReader, repair_recording
from evaluation.replay import format_info, recording_info, replay, rewrite_robot
from evaluation.replay import main as replay_main
from runtime.bus import ZenohBus
from schemas.codec import encode
from schemas.mission import Mission
from schemas.perception import Observation
from schemas.planner import Decision
from schemas.simulator import LaserScan, Odometry, TruthState
from tests.contract.examples import EXAMPLES
from tests.fakes import FakeBus


def _record_examples(path, bus=None):
    bus = bus or FakeBus()
    with Recorder(bus, path, flush_period_s=0.05) as recorder:
        for msg in EXAMPLES.values():
            bus.inject(msg)
        bus.inject(EXAMPLES[Odometry].model_copy(update={"stamp_ns": 2_000_000_000, "tick": 20}))
        bus.inject(EXAMPLES[Mission])
    return recorder


def test_every_sample_becomes_a_raw_channel_with_its_bytes_schema_and_simulated_log_time(tmp_path):
    path = tmp_path / "run.mcap"
    _record_examples(path)
    raw = [m for m in RecordingReader(path) if m.is_raw]
    keys = {cls.key("tb3") for cls in EXAMPLES}
    assert {m.topic for m in raw} == keys
    for m in raw:
        cls = next(c for c in EXAMPLES if c.key("tb3") == m.topic)
        assert m.message_encoding == "msgpack"
        assert m.metadata["schema"] == cls.SCHEMA and m.metadata["version"] == str(cls.VERSION)
        assert m.metadata["encoding"] == f"application/msgpack;{cls.SCHEMA}/{cls.VERSION}"
        assert m.schema == cls.SCHEMA
    first = {m.topic: m for m in reversed(raw)}
    assert first[LaserScan.key("tb3")].data == encode(EXAMPLES[LaserScan])[0]
    # log time is the latest simulated stamp: 0.1 s after the first scan, 2 s after the late odometry
    assert first[LaserScan.key("tb3")].log_time_ns == 100_000_000
    missions = [m for m in raw if m.topic == Mission.key("tb3")]
    assert [m.log_time_ns for m in missions] == [100_000_000, 2_000_000_000]  # only sim/* messages advance time
    assert all(m.publish_time_ns > 1_600_000_000 * 10**9 for m in raw)


def test_publish_times_never_go_back_in_file_order(tmp_path):
    path = tmp_path / "run.mcap"
    writer = RecordingWriter(path, robot_id="tb3")
    payload, encoding = encode(EXAMPLES[Odometry])
    for publish_ns in (5, 9, 7, 12):  # two callback threads stamped 9 and 7, queued 9 first
        writer.write_sample(Odometry.key("tb3"), payload, encoding, publish_ns=publish_ns)
    writer.close()
    raw = [m.publish_time_ns for m in RecordingReader(path) if m.is_raw]
    assert raw == [5, 9, 9, 12]


def test_the_foxglove_channels_are_written_with_jsonschema_schemas(tmp_path):
    path = tmp_path / "run.mcap"
    _record_examples(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c for c in summary.channels.values()}
        for topic, schema_name in foxglove.TOPIC_SCHEMAS.items():
            channel = topics[topic]
            assert channel.message_encoding == "json"
            schema = summary.schemas[channel.schema_id]
            assert (schema.name, schema.encoding) == (schema_name, "jsonschema")
            assert summary.statistics.channel_message_counts[channel.id] >= 1


def test_a_recording_cut_by_a_crash_keeps_every_flushed_message(tmp_path):
    path = tmp_path / "run.mcap"
    writer = RecordingWriter(path, robot_id="tb3")
    scan_payload, scan_encoding = encode(EXAMPLES[LaserScan])
    for i in range(50):
        writer.write_sample(LaserScan.key("tb3"), scan_payload, scan_encoding, publish_ns=i)
    writer.flush()
    crashed = tmp_path / "crashed.mcap"
    shutil.copy(path, crashed)  # what a SIGKILL leaves: no summary, no footer
    for i in range(50, 60):
        writer.write_sample(LaserScan.key("tb3"), scan_payload, scan_encoding, publish_ns=i)
    writer.flush()
    half_chunk = tmp_path / "half.mcap"
    half_chunk.write_bytes(path.read_bytes()[: crashed.stat().st_size + 200])  # killed in the middle of a write
    writer.close()

    for cut, expected in ((crashed, 50), (half_chunk, 50), (path, 60)):
        reader = RecordingReader(cut)
        scans = [m for m in reader if m.topic == LaserScan.key("tb3")]
        assert len(scans) == expected, cut.name
        assert reader.truncated == (cut != path)
        assert [m.publish_time_ns for m in scans] == list(range(expected))
    info = recording_info(crashed)
    assert info["truncated"] and info["channels"][LaserScan.key("tb3")]["count"] == 50
    assert "TRUNCATED" in format_info(info)

    repaired = tmp_path / "repaired.mcap"
    assert repair_recording(half_chunk, repaired) == (50 + 50, True)  # the raw scans and their Foxglove scans
    with open(repaired, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 100
        scans = [m for _, c, m in reader.iter_messages(topics=[LaserScan.key("tb3")])]
        assert [m.publish_time for m in scans] == list(range(50))
        assert {c.topic: c.metadata.get("schema") for c in summary.channels.values()}[LaserScan.key("tb3")] == \
            LaserScan.SCHEMA
    repaired_info = recording_info(repaired)
    assert not repaired_info["truncated"] and repaired_info["metadata"]["cogmap"]["robot_id"] == "tb3"
    with pytest.raises(RecordingError, match="another file"):
        repair_recording(repaired, repaired)


def test_a_recorder_killed_before_its_first_flush_leaves_an_empty_truncated_recording(tmp_path):
    for content in (b"", b"\x89MC"):
        path = tmp_path / "early.mcap"
        path.write_bytes(content)
        reader = RecordingReader(path)
        assert list(reader) == [] and reader.truncated
    writer = RecordingWriter(tmp_path / "fresh.mcap", robot_id="tb3")
    reader = RecordingReader(tmp_path / "fresh.mcap")  # the header is on disk before any message
    assert list(reader) == [] and reader.truncated and reader.metadata["cogmap"]["robot_id"] == "tb3"
    writer.close()


def test_a_file_that_is_not_a_recording_is_a_clear_error(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        list(RecordingReader(bad))
    with pytest.raises(RecordingError, match="cannot open"):
        list(RecordingReader(tmp_path / "missing.mcap"))


def _timed_recording(path):
    writer = RecordingWriter(path, robot_id="tb3")
    truth_payload, truth_encoding = encode(EXAMPLES[TruthState])
    for i, (cls, publish_s) in enumerate(((Mission, 10.0), (Observation, 11.0), (TruthState, 11.5), (Odometry, 13.0))):
        payload, encoding = encode(EXAMPLES[cls]) if cls is not TruthState else (truth_payload, truth_encoding)
        writer.write_raw(cls.key("tb3"), payload, encoding, log_ns=i, publish_ns=int(publish_s * 1e9))
    payload, encoding = encode(EXAMPLES[Decision])  # a raw channel and a Foxglove one (not replayed)
    writer.write_sample(Decision.key("tb3"), payload, encoding, publish_ns=int(14e9))
    writer.close()


class FakeClock:
    def __init__(self):
        self.now = 100.0
        self.sleeps = []

    def __call__(self):
        return self.now

    def sleep(self, seconds):
        self.sleeps.append(round(seconds, 6))
        self.now += seconds


def test_replay_publishes_in_order_with_the_gaps_divided_by_speed_and_without_truth(tmp_path):
    path = tmp_path / "run.mcap"
    _timed_recording(path)
    bus, clock = FakeBus(), FakeClock()
    stats = replay(path, bus, speed=2.0, sleep=clock.sleep, clock=clock)
    assert [k for k, _, _ in bus.raw_published] == [Mission.key("tb3"), Observation.key("tb3"), Odometry.key("tb3"),
                                                    Decision.key("tb3")]
    assert clock.sleeps == [0.5, 1.0, 0.5]  # publish times 10, 11, (11.5 truth), 13, 14 s at speed 2
    assert stats.messages == 4 and stats.skipped_truth == 1
    received = []
    bus.subscribe(Observation, received.append, lambda *a: None)
    replay(path, bus, speed=0, robot_id="tb3", sleep=clock.sleep, clock=clock)
    assert received == [EXAMPLES[Observation]]


def test_replay_rewrites_the_robot_and_selects_keys_and_truth_on_request(tmp_path):
    path = tmp_path / "run.mcap"
    _timed_recording(path)
    bus, clock = FakeBus(), FakeClock()
    replay(path, bus, speed=0, robot_id="r2", with_truth=True, keys=["cogmap/*/sim/**"], sleep=clock.sleep,
           clock=clock)
    assert [k for k, _, _ in bus.raw_published] == ["cogmap/r2/sim/truth/v1", "cogmap/r2/sim/odom/v1"]
    assert clock.sleeps == []
    assert rewrite_robot("cogmap/tb3/sim/odom/v1", "x") == "cogmap/x/sim/odom/v1"
    assert rewrite_robot("other/key", "x") == "other/key"


def test_info_counts_every_channel_and_the_durations(tmp_path):
    path = tmp_path / "run.mcap"
    _timed_recording(path)
    info = recording_info(path)
    assert info["messages"] == 6 and info["channel_count"] == 6 and not info["truncated"]
    assert info["channels"][foxglove.TOPIC_DECISIONS]["kind"] == "foxglove"
    assert info["schemas"]["foxglove.Log"] == 1
    assert info["channels"][Mission.key("tb3")] | {"first_log_s": 0} == {
        "kind": "raw", "message_encoding": "msgpack", "schema": "mission.Mission", "version": 1, "count": 1,
        "bytes": len(encode(EXAMPLES[Mission])[0]), "first_log_s": 0, "last_log_s": 0.0}
    assert info["wall_duration_s"] == pytest.approx(4.0)
    assert info["schemas"]["sim.TruthState/1"] == 1
    assert info["metadata"]["cogmap"]["robot_id"] == "tb3"
    assert Mission.key("tb3") in format_info(info)


def test_free_path_never_replaces_a_recording(tmp_path):
    first = tmp_path / "run.mcap"
    assert free_path(first) == first
    first.write_bytes(b"")
    assert free_path(first) == tmp_path / "run-2.mcap"


@pytest.fixture
def no_connection(monkeypatch):
    """Every zenoh session a command opens fails the test: its checks must come before connecting."""

    def refuse(*args, **kwargs):
        raise AssertionError("the command connected before checking its arguments")

    monkeypatch.setattr(ZenohBus, "open", refuse)


@pytest.mark.parametrize("case", ["missing", "not_mcap", "folder", "negative_speed", "bad_keys"])
def test_replay_fails_on_a_bad_argument_in_one_line_before_connecting(tmp_path, capsys, no_connection, case):
    path = tmp_path / "run.mcap"
    _timed_recording(path)
    not_mcap = tmp_path / "map.yaml"
    not_mcap.write_text("image: map.pgm\n")
    argv, code, expected = {
        "missing": ([str(tmp_path / "missing.mcap")], 1, "cannot open"),
        "not_mcap": ([str(not_mcap)], 1, "is not an MCAP file"),
        "folder": ([str(tmp_path)], 1, "Is a directory"),
        "negative_speed": ([str(path), "--speed", "-1"], 2, "--speed must be >= 0"),
        "bad_keys": ([str(path), "--keys", "cogmap//sim"], 2, "--keys: invalid key expression 'cogmap//sim': empty"),
    }[case]
    assert replay_main(argv) == code
    err = capsys.readouterr().err
    assert err.startswith("cogmap replay: ") and expected in err and err.count("\n") == 1, err


def test_repair_with_its_arguments_swapped_leaves_the_crashed_recording_as_it_was(tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    _timed_recording(cut)
    cut.write_bytes(cut.read_bytes()[:-200])  # a recording without its summary
    before = cut.read_bytes()
    # 'cogmap replay --repair cut.mcap fixed.mcap': the OUT file is the recording, the source missing
    assert replay_main(["--repair", str(cut), str(tmp_path / "fixed.mcap")]) == 1
    assert "cannot open" in capsys.readouterr().err
    assert cut.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcap"], "no partial or temporary file is left"
    not_mcap = tmp_path / "notes.txt"
    not_mcap.write_text("hello")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        repair_recording(not_mcap, cut)
    assert cut.read_bytes() == before
    copied, truncated = repair_recording(cut, tmp_path / "fixed.mcap")
    assert truncated and copied == len(list(RecordingReader(tmp_path / "fixed.mcap")))


@pytest.mark.parametrize("case", ["folder", "under_a_file", "negative_duration", "bad_keys"])
def test_record_fails_on_a_bad_argument_in_one_line_before_connecting(tmp_path, capsys, no_connection, case):
    a_file = tmp_path / "map.yaml"
    a_file.write_text("image: map.pgm\n")
    argv, code, expected = {
        "folder": ([str(tmp_path)], 1, "it is a folder"),
        "under_a_file": ([str(a_file / "run.mcap")], 1, f"{a_file} is a file, not a folder"),
        "negative_duration": ([str(tmp_path / "r.mcap"), "--duration", "-1"], 2, "--duration must be >= 0"),
        "bad_keys": ([str(tmp_path / "r.mcap"), "--keys", "cogmap/#"], 2, "--keys: invalid key expression"),
    }[case]
    assert record_main(argv) == code
    err = capsys.readouterr().err
    assert err.startswith("cogmap record: ") and expected in err and err.count("\n") == 1, err
    assert a_file.read_text() == "image: map.pgm\n" and not (tmp_path / "r.mcap").exists()
