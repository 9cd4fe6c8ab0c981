"""Transport benchmark: round trips and throughput between two processes through a router.

The topology is the composition's: a router process, a "ping" process (this one) and a "pong"
process, both zenoh clients. Messages are real cogmap messages, encoded and decoded at both ends
(``TruthState`` of about 410 B for small, ``CameraFrames`` of 64 KB for large).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

import zenoh

from runtime.zconfig import client_settings, zenoh_config
from schemas.base import Image
from schemas.codec import decode_any, encode
from schemas.simulator import CameraExtrinsics, CameraFrames, CameraImage, CameraIntrinsics, TruthState

PING = "cogmap/bench/ping"
PONG = "cogmap/bench/pong"
DONE = "cogmap/bench/done"


def small_message(i: int) -> TruthState:
    """About 410 B of msgpack (a ``TruthState``, with the fleet fields of rev 3 empty)."""
    return TruthState(stamp_ns=1_000_000_000 + i, tick=i, sim_time_s=0.1 * i, true_x_m=1.234567, true_y_m=-2.3456,
                      true_yaw_rad=0.1234, distance_m=12.5, covered_m2=40.25, coverage_fraction=0.17,
                      free_area_m2=237.5, contacts=0)


def large_message(i: int) -> CameraFrames:
    """About 64 KB: one 160x136 BGR image."""
    img = Image(width_px=160, height_px=136, encoding="bgr8", data=bytes(160 * 136 * 3))
    cam = CameraImage(camera_name="front", image=img, intrinsics=CameraIntrinsics(fx_px=50, fy_px=50, cx_px=80,
                      cy_px=68), extrinsics=CameraExtrinsics(), hfov_rad=2.0)
    return CameraFrames(stamp_ns=i, tick=i, cameras=[cam])


def pong(endpoint: str) -> int:
    """Echo every ping (decoded and re-encoded) until the ``done`` key is written."""
    with zenoh.open(zenoh_config(client_settings(endpoint))) as session:
        pub = session.declare_publisher(PONG, congestion_control=zenoh.CongestionControl.BLOCK)
        sub = session.declare_subscriber(f"{PING}/**", zenoh.handlers.FifoChannel(4096))
        done = session.declare_subscriber(DONE, zenoh.handlers.RingChannel(1))
        token = session.liveliness().declare_token("cogmap/bench/alive/pong")
        count = 0
        while done.try_recv() is None:
            sample = sub.try_recv()
            if sample is None:
                sample = sub.recv()
            key = str(sample.key_expr)
            if key.endswith("/count"):
                pub.put(json.dumps({"count": count}).encode(), encoding="text/plain")
                count = 0
                continue
            msg = decode_any(sample.payload.to_bytes(), str(sample.encoding))
            if key.endswith("/oneway"):
                count += 1
                continue
            payload, encoding = encode(msg)
            pub.put(payload, encoding=encoding)
        token.undeclare()
    return 0


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def run(*, rounds: int, warmup: int, throughput_n: int) -> dict[str, Any]:
    """Start a router and a pong process, measure, stop them; return the results."""
    router = subprocess.Popen([sys.executable, "-m", "runtime.router", "--listen", "tcp/127.0.0.1:0"],
                              stdout=subprocess.PIPE, text=True)
    procs: list[subprocess.Popen[Any]] = [router]
    try:
        endpoint = router.stdout.readline().strip() if router.stdout else ""
        procs.append(subprocess.Popen([sys.executable, "-m", "runtime.transport_bench", "--pong",
                                       "--connect", endpoint]))
        with zenoh.open(zenoh_config(client_settings(endpoint))) as session:
            replies = session.declare_subscriber(PONG, zenoh.handlers.FifoChannel(8192))
            deadline = time.monotonic() + 10
            while not list(session.liveliness().get("cogmap/bench/alive/pong", timeout=0.5)):
                if time.monotonic() > deadline:
                    raise RuntimeError("pong process did not come up")
            pub = session.declare_publisher(f"{PING}/rtt", congestion_control=zenoh.CongestionControl.BLOCK)

            def rtt(make: Any) -> list[float]:
                out = []
                for i in range(warmup + rounds):
                    payload, encoding = encode(make(i))
                    t0 = time.perf_counter()
                    pub.put(payload, encoding=encoding)
                    sample = replies.recv()
                    decode_any(sample.payload.to_bytes(), str(sample.encoding))
                    if i >= warmup:
                        out.append((time.perf_counter() - t0) * 1000.0)
                return out

            small = rtt(small_message)
            large = rtt(large_message)
            small_size = len(encode(small_message(0))[0])
            large_size = len(encode(large_message(0))[0])
            oneway = session.declare_publisher(f"{PING}/oneway", congestion_control=zenoh.CongestionControl.BLOCK)
            payload, encoding = encode(small_message(1))
            t0 = time.perf_counter()
            for _ in range(throughput_n):
                oneway.put(payload, encoding=encoding)
            session.put(f"{PING}/count", b"?", congestion_control=zenoh.CongestionControl.BLOCK)
            received = json.loads(replies.recv().payload.to_bytes())["count"]
            elapsed = time.perf_counter() - t0
            session.put(DONE, b"1")
        return {
            "rtt_small_p50_ms": round(statistics.median(small), 4),
            "rtt_small_p99_ms": round(_percentile(small, 0.99), 4),
            "rtt_large_p50_ms": round(statistics.median(large), 4),
            "rtt_large_p99_ms": round(_percentile(large, 0.99), 4),
            "throughput_msgs_per_s": round(received / elapsed, 1),
            "throughput_lost": throughput_n - received,
            "small_payload_b": small_size,
            "large_payload_b": large_size,
            "rounds": rounds,
            "topology": "router process + two client processes on tcp/127.0.0.1",
            "target_rtt_small_p50_ms": 0.5,
        }
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap bench transport``."""
    parser = argparse.ArgumentParser(prog="cogmap bench transport", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print JSON (the default and only format)")
    parser.add_argument("--rounds", type=int, default=2000, help="measured round trips per size")
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--throughput-n", type=int, default=50_000, help="one-way messages for throughput")
    parser.add_argument("--quick", action="store_true", help="a short run (tests)")
    parser.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--connect", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pong:
        return pong(args.connect)
    if args.quick:
        args.rounds, args.warmup, args.throughput_n = 50, 10, 2000
    sys.stdout.write(json.dumps(run(rounds=args.rounds, warmup=args.warmup, throughput_n=args.throughput_n)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
