"""``cogmap replay``: publish a recorded run on zenoh again, or describe a recording.

``cogmap replay FILE.mcap`` re-publishes the raw channels of a recording (``cogmap record`` or
``cogmap explore --record``) on their keys with their zenoh encodings, in the order they were
recorded, with the recorded gaps between publish times divided by ``--speed`` (``--speed 0``: as
fast as possible). ``cogmap monitor``, a belief or planner, or any other subscriber then sees the
run again. ``--robot ID`` rewrites the robot id segment of every key; ``--keys`` selects channels.

Ground truth (``sim/truth``) is not published unless ``--with-truth``: it is the evaluator's
alone. No agent service may read it, the secure profile lets only the simulator publish it, and a
harness or ``cogmap explore`` listening on the same robot would score the recorded truth as if it
were the live robot's. Velocity commands and teleports are replayed like everything else, so
replay into a composition without a simulator (or leave them out with ``--keys``).

``cogmap replay --info FILE.mcap`` prints the channels, their message counts and schemas, and the
recording's duration (``--json`` for JSON). A recording cut short by a crash is read in streaming
mode up to its last flushed chunk, and is reported as truncated; ``cogmap replay --repair OUT.mcap
FILE.mcap`` writes a finished copy of it (summary and index) for tools that need one.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evaluation.errors import RecordingError
from evaluation.recorded import RecordedMessage, RecordingReader, repair_recording
from runtime.bus import Bus, ZenohBus, check_key_expr, describe_zenoh_error, key_matches
from runtime.settings import add_connection_args, zenoh_settings_from_args
from schemas.errors import ConfigError
from schemas.keys import check_segment
from schemas.simulator import TruthState

log = logging.getLogger(__name__)


def rewrite_robot(key: str, robot_id: str) -> str:
    """``key`` with its robot id segment (``cogmap/<robot>/...``) replaced by ``robot_id``."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != "cogmap":
        return key
    parts[1] = robot_id
    return "/".join(parts)


def is_truth(msg: RecordedMessage) -> bool:
    """Whether ``msg`` is ground truth (``sim.TruthState``)."""
    return msg.metadata.get("schema") == TruthState.SCHEMA


@dataclass
class ReplayStats:
    """What a replay published."""

    messages: int = 0
    skipped_truth: int = 0
    channels: int = 0
    wall_s: float = 0.0
    truncated: bool = False


def replay(path: Path, bus: Bus, *, speed: float = 1.0, robot_id: str | None = None, with_truth: bool = False,
           keys: Sequence[str] = (), sleep: Callable[[float], None] = time.sleep,
           clock: Callable[[], float] = time.monotonic) -> ReplayStats:
    """Publish the raw channels of the recording at ``path`` on ``bus``.

    Args:
        path: The recording.
        bus: Where to publish (``publish_raw``).
        speed: Recorded publish-time gaps are divided by this; 0 publishes as fast as possible.
        robot_id: Replace the robot id segment of every key (None keeps the recorded ones).
        with_truth: Also publish ``sim/truth``.
        keys: Key expressions of the recorded keys to publish (empty: all).
        sleep: Waits that many seconds (tests pass a fake).
        clock: Monotonic seconds (tests pass a fake).

    Raises:
        RecordingError: the file cannot be read.
        ConfigError: ``speed`` is negative or a key expression is invalid.
    """
    check_speed(speed)
    check_key_exprs(keys)
    stats = ReplayStats()
    reader = RecordingReader(path)
    first: tuple[int, float] | None = None
    topics: set[str] = set()
    start = clock()
    for msg in reader:
        if not msg.is_raw:
            continue
        if keys and not _selected(msg.topic, keys):
            continue
        if is_truth(msg) and not with_truth:
            stats.skipped_truth += 1
            continue
        if first is None:
            first = (msg.publish_time_ns, clock())
        elif speed > 0:
            due = first[1] + (msg.publish_time_ns - first[0]) / 1e9 / speed
            delay = due - clock()
            if delay > 0:
                sleep(delay)
        key = rewrite_robot(msg.topic, robot_id) if robot_id else msg.topic
        bus.publish_raw(key, msg.data, msg.metadata["encoding"])
        stats.messages += 1
        topics.add(key)
    stats.channels = len(topics)
    stats.wall_s = clock() - start
    stats.truncated = reader.truncated
    return stats


def check_speed(speed: float) -> None:
    """Raise ``ConfigError`` if ``speed`` is no replay speed (negative or NaN)."""
    if not speed >= 0:
        raise ConfigError(f"--speed must be >= 0 (0: as fast as possible), got {speed}")


def check_key_exprs(keys: Sequence[str]) -> None:
    """Raise ``ConfigError`` if one of ``keys`` is not a valid key expression."""
    for expr in keys:
        try:
            check_key_expr(expr)
        except ValueError as exc:
            raise ConfigError(f"--keys: {exc}") from exc


def _selected(key: str, keys: Sequence[str]) -> bool:
    try:
        return any(key_matches(expr, key) for expr in keys)
    except ValueError:
        return False  # a recorded key that is no valid key expression matches nothing


def recording_info(path: Path) -> dict[str, Any]:
    """Channels, message counts, schemas and duration of a recording (JSON-able).

    Raises:
        RecordingError: the file cannot be read.
    """
    reader = RecordingReader(path)
    channels: dict[str, dict[str, Any]] = {}
    log_times: list[int] = []
    publish_times: list[int] = []
    for msg in reader:
        entry = channels.get(msg.topic)
        if entry is None:
            entry = channels[msg.topic] = {
                "kind": "raw" if msg.is_raw else "foxglove", "message_encoding": msg.message_encoding,
                "schema": msg.schema, "version": int(msg.metadata["version"]) if msg.is_raw else None,
                "count": 0, "bytes": 0, "first_log_s": msg.log_time_ns / 1e9}
        entry["count"] += 1
        entry["bytes"] += len(msg.data)
        entry["last_log_s"] = msg.log_time_ns / 1e9
        if not log_times:
            log_times = [msg.log_time_ns, msg.log_time_ns]
            publish_times = [msg.publish_time_ns, msg.publish_time_ns]
        log_times = [min(log_times[0], msg.log_time_ns), max(log_times[1], msg.log_time_ns)]
        publish_times = [min(publish_times[0], msg.publish_time_ns), max(publish_times[1], msg.publish_time_ns)]
    schemas: dict[str, int] = {}
    for entry in channels.values():
        name = entry["schema"] + (f"/{entry['version']}" if entry["version"] is not None else "")
        schemas[name] = schemas.get(name, 0) + entry["count"]
    return {
        "file": str(path), "size_bytes": path.stat().st_size, "truncated": reader.truncated,
        "messages": sum(e["count"] for e in channels.values()), "channel_count": len(channels),
        "sim_start_s": log_times[0] / 1e9 if log_times else 0.0,
        "sim_duration_s": (log_times[1] - log_times[0]) / 1e9 if log_times else 0.0,
        "wall_duration_s": (publish_times[1] - publish_times[0]) / 1e9 if publish_times else 0.0,
        "metadata": reader.metadata, "schemas": dict(sorted(schemas.items())),
        "channels": dict(sorted(channels.items(), key=lambda item: (item[1]["kind"] != "raw", item[0]))),
    }


def format_info(info: dict[str, Any]) -> str:
    """The ``--info`` table."""
    state = ("TRUNCATED (no summary: read in streaming mode up to the last flushed chunk)" if info["truncated"]
             else "complete")
    lines = [f"{info['file']}: {info['size_bytes'] / 1e6:.2f} MB, {info['messages']} messages on "
             f"{info['channel_count']} channels, {state}",
             f"simulated time {info['sim_start_s']:.1f} s + {info['sim_duration_s']:.1f} s, "
             f"wall clock {info['wall_duration_s']:.1f} s", "",
             f"{'CHANNEL':<44} {'KIND':<8} {'SCHEMA':<26} {'COUNT':>7} {'BYTES':>10}"]
    for topic, c in info["channels"].items():
        schema = c["schema"] + (f"/{c['version']}" if c["version"] is not None else "")
        lines.append(f"{topic:<44} {c['kind']:<8} {schema:<26} {c['count']:>7} {c['bytes']:>10}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap replay FILE.mcap`` and ``cogmap replay --info FILE.mcap``."""
    parser = argparse.ArgumentParser(prog="cogmap replay", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("file", type=Path, metavar="FILE.mcap", help="a recording")
    parser.add_argument("--info", action="store_true", help="describe the recording instead of replaying it")
    parser.add_argument("--json", action="store_true", help="with --info: print JSON")
    parser.add_argument("--repair", type=Path, metavar="OUT.mcap",
                        help="write a finished copy (summary, index) of a recording cut short by a crash, and exit")
    parser.add_argument("--speed", type=float, default=1.0, metavar="X",
                        help="replay X times faster than recorded (default 1; 0: as fast as possible, in order)")
    parser.add_argument("--robot", dest="rewrite_robot", metavar="ID",
                        help="publish under robot id ID instead of the recorded one (rewrites cogmap/<robot>/...)")
    parser.add_argument("--keys", action="append", default=[], metavar="KEYEXPR",
                        help="replay only recorded keys matching KEYEXPR (repeatable), e.g. "
                        "'cogmap/*/perception/observation/v1'")
    parser.add_argument("--with-truth", action="store_true",
                        help="also publish ground truth (sim/truth); off by default because truth is the "
                        "evaluator's only: agent services must never see it and a live harness would score it")
    parser.add_argument("--settle-s", type=float, default=0.5,
                        help="wait this long after connecting before the first message (subscriptions propagate)")
    add_connection_args(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s replay %(levelname)s %(message)s")
    try:
        if args.info:
            info = recording_info(args.file)
            sys.stdout.write((json.dumps(info, indent=1) if args.json else format_info(info)) + "\n")
            return 0
        if args.repair is not None:
            copied, truncated = repair_recording(args.file, args.repair)
            sys.stderr.write(f"wrote {copied} messages to {args.repair}"
                             f"{' (the source was truncated)' if truncated else ''}\n")
            return 0
        # everything a user can get wrong fails before connecting (a missing file is not a timeout)
        if args.rewrite_robot:
            check_segment(args.rewrite_robot, what="--robot")
        check_speed(args.speed)
        check_key_exprs(args.keys)
        RecordingReader(args.file).check()
        with ZenohBus.open(zenoh_settings_from_args(args), robot_id=args.rewrite_robot or args.robot_id) as bus:
            deadline = time.monotonic() + 10.0
            while not bus.is_connected() and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(max(0.0, args.settle_s))
            stats = replay(args.file, bus, speed=args.speed, robot_id=args.rewrite_robot,
                           with_truth=args.with_truth, keys=args.keys)
            time.sleep(0.2)  # let the session's queue drain before it closes
    except (RecordingError, ConfigError, ValueError) as exc:
        sys.stderr.write(f"cogmap replay: {exc}\n")
        return 2 if isinstance(exc, ConfigError | ValueError) else 1
    except KeyboardInterrupt:
        sys.stderr.write("cogmap replay: interrupted\n")
        return 130
    except Exception as exc:  # zenoh raises its own ZError type when it cannot connect
        sys.stderr.write(f"cogmap replay: cannot replay: {describe_zenoh_error(exc)}\n")
        return 1
    note = f", {stats.skipped_truth} ground-truth messages left out (--with-truth)" if stats.skipped_truth else ""
    note += ", the recording is truncated" if stats.truncated else ""
    sys.stderr.write(f"replayed {stats.messages} messages on {stats.channels} keys in {stats.wall_s:.1f} s{note}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
