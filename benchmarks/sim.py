"""``cogmap bench sim``: simulator costs. Targets: scan <= 1.5 ms, camera rig <= 5 ms, >= 500 lockstep ticks/s.

In-process: a full lidar scan (ray casts, noise, message), the camera rig render, one physics tick and
one step (physics substeps, odometry, the next tick's exact scan and coverage) and one whole tick
(step plus the scan, odometry and truth messages), over poses of a drive through the
world. Over zenoh: the simulator service as its own process (``python -m services.simulator``), a
router in this process and a trivial driver here that answers each ``Odometry`` of tick ``k`` with
``Twist(tick=k)``; ``lockstep_ticks_per_s`` is the rate of that loop. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import queue
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np

from schemas.motion import Twist
from schemas.simulator import Odometry
from services.simulator.core import Simulator


def _p(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def _drive(sim: Simulator, rng: np.random.Generator) -> Callable[[], None]:
    """A wandering command: forward at top speed, turning away from close lidar returns."""
    def command() -> None:
        r = sim.true_ranges()
        front = np.concatenate([r[:30], r[-30:]])
        w = 1.5 if np.min(front) < 0.6 else float(rng.normal(0.0, 0.4))
        sim.step(0.26 if np.min(front) >= 0.4 else 0.0, w)
    return command


def in_process(world: str, ticks: int) -> dict[str, Any]:
    """Time scan, camera rig, physics step and whole tick in this process."""
    sim = Simulator.from_world(world, seed=0)
    rng = np.random.default_rng(0)
    command = _drive(sim, rng)
    scan_ms: list[float] = []
    cam_ms: list[float] = []
    step_ms: list[float] = []
    tick_ms: list[float] = []
    for _ in range(ticks):
        x, y, yaw = sim.true_pose
        t0 = time.perf_counter()
        true = sim.lidar.true_ranges(sim.physics.space, x, y, yaw)
        ranges = sim.lidar.measure(true, rng)
        sim.lidar.message(sim.tick, ranges, stamp_ns=sim.stamp_ns)
        t1 = time.perf_counter()
        sim.cameras.render(x, y, yaw)
        t2 = time.perf_counter()
        command()
        t3 = time.perf_counter()
        sim.tick_messages()
        t4 = time.perf_counter()
        scan_ms.append((t1 - t0) * 1e3)
        cam_ms.append((t2 - t1) * 1e3)
        step_ms.append((t3 - t2) * 1e3)
        tick_ms.append((t4 - t2) * 1e3)
    return {
        "scan_ms_p50": _p(scan_ms, 50), "scan_ms_p95": _p(scan_ms, 95),
        "camera_rig_ms_p50": _p(cam_ms, 50), "camera_rig_ms_p95": _p(cam_ms, 95),
        "step_ms_p50": _p(step_ms, 50),
        "tick_in_process_ms_p50": _p(tick_ms, 50),
        "static_shapes": sim.physics.static_shape_count,
        "camera_shapes": sim.cameras.shape_count,
        "beams": sim.config.lidar.beam_count,
        "camera_rig": f"{len(sim.config.camera.cameras)}x{sim.config.camera.height_px}x{sim.config.camera.width_px}",
        "distance_driven_m": sim.distance_m,
    }


def lockstep(world: str, ticks: int, warmup: int) -> dict[str, Any]:
    """Drive the simulator service process tick by tick over zenoh through an in-process router."""
    from runtime.bus import ZenohBus
    from runtime.router import Router
    from runtime.zconfig import client_settings

    with Router(["tcp/127.0.0.1:0"]) as router:
        proc = subprocess.Popen(
            [sys.executable, "-m", "services.simulator", "--connect", router.endpoint, "--log-level", "WARNING",
             "--set", f"world={world}", "--set", "republish_period_s=0.2"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            with ZenohBus.open(client_settings(router.endpoint, connect_timeout_ms=5000), robot_id="tb3") as bus:
                inbox: queue.Queue[Odometry] = queue.Queue()
                bus.subscribe(Odometry, lambda msg: inbox.put(cast(Odometry, msg)), lambda *_: None)
                deadline = time.monotonic() + 60
                expected = None
                started = 0.0
                driven = 0
                while driven < warmup + ticks:
                    if time.monotonic() > deadline or proc.poll() is not None:
                        err = proc.stderr.read().decode()[-2000:] if proc.poll() is not None and proc.stderr else ""
                        raise RuntimeError(f"lockstep benchmark stalled after {driven} ticks {err}")
                    try:
                        odom = inbox.get(timeout=1.0)
                    except queue.Empty:
                        continue
                    if expected is not None and odom.tick != expected:
                        continue
                    if driven == warmup:
                        started = time.perf_counter()
                    bus.publish(Twist(tick=odom.tick, v_mps=0.2, w_radps=0.3))
                    expected = odom.tick + 1
                    driven += 1
                while True:
                    odom = inbox.get(timeout=10.0)
                    if odom.tick == expected:
                        break
                elapsed = time.perf_counter() - started
        finally:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
    return {"lockstep_ticks_per_s": ticks / elapsed, "lockstep_ticks": ticks}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object."""
    parser = argparse.ArgumentParser(prog="cogmap bench sim", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--world", default="warehouse_large", help="world name or map yaml")
    parser.add_argument("--ticks", type=int, default=400, help="in-process ticks to time")
    parser.add_argument("--lockstep-ticks", type=int, default=1000, help="lockstep ticks over zenoh")
    parser.add_argument("--quick", action="store_true", help="a short run (smoke test)")
    parser.add_argument("--no-zenoh", action="store_true", help="skip the lockstep run over zenoh")
    parser.add_argument("--json", action="store_true", help="print JSON (always on; accepted for uniformity)")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    ticks = 40 if args.quick else args.ticks
    lock_ticks = 100 if args.quick else args.lockstep_ticks
    result: dict[str, Any] = {"benchmark": "sim", "world": args.world}
    result.update(in_process(args.world, ticks))
    if not args.no_zenoh:
        result.update(lockstep(args.world, lock_ticks, warmup=20))
    result["targets"] = {"scan_ms_p50": 1.5, "camera_rig_ms_p50": 5.0, "lockstep_ticks_per_s": 500}
    sys.stdout.write(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
