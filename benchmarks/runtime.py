"""``cogmap bench runtime``: how fast a composition brings a killed service back, and how fast it stops.

Targets (the limits the integration tests asserted before speed moved here): a service killed with
SIGKILL is alive on the bus again within 5 s, restart back-off included (``restart.alive_s_max``);
``cogmap down`` returns within 3.5 s (``stop.down_s``); ``cogmap up`` exits within 3 s of SIGINT or
SIGTERM (``stop.sigint_s``, ``stop.sigterm_s``); nothing is left running (``stop.orphans`` 0).

Every measurement runs ``python -m cli.main up`` on a composition written for it (its own router
on a free loopback port, one service: ``--service``, default ``motion``) with its own state folder,
so a composition the user runs is never touched. The restart measurement kills the service
``--trials`` times in a row: the supervisor's back-off doubles with each failure, so each trial
reports its back-off and the time above it (``overhead_s``). ``respawn_s`` is the time until the
state file shows a new pid, ``alive_s`` until the new process's liveliness token is on the bus.
Every process started here is stopped before the command returns.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from runtime.bus import ZenohBus
from runtime.supervisor import pid_alive
from runtime.zconfig import client_settings

TARGETS = {"restart_alive_s_max": 5.0, "down_s": 3.5, "sigint_s": 3.0, "sigterm_s": 3.0}
WAIT_S = 30.0
"""Longest wait for any step before the benchmark gives up on it (then reported as None)."""
SERVICES = ("motion", "planner", "belief", "perception", "simulator")


def compose_text(name: str, service: str, backoff_s: float) -> str:
    """A composition of a router on a free loopback port and one service."""
    return (f'name = "{name}"\nrobot_id = "tb3"\n\n[router]\nlisten = ["tcp/127.0.0.1:0"]\n\n'
            f'[restart]\npolicy = "on-failure"\nmax_restarts = 10\nbackoff_initial_s = {backoff_s}\n'
            f'backoff_max_s = 5.0\n\n[services.{service}]\n')


def _wait(predicate: Callable[[], Any], timeout_s: float = WAIT_S, period_s: float = 0.01) -> float | None:
    """Seconds until ``predicate()`` is true, None if it never was within ``timeout_s``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if predicate():
            return time.monotonic() - t0
        time.sleep(period_s)
    return None


class Composition:
    """One ``cogmap up`` in its own state folder; ``close()`` stops it and anything it left."""

    def __init__(self, folder: Path, service: str, backoff_s: float, tag: str):
        self.name = f"bench-runtime-{os.getpid()}-{tag}"
        self.service = service
        self.env = {**os.environ, "COGMAP_STATE_DIR": str(folder / "state")}
        path = folder / f"{tag}.toml"
        path.write_text(compose_text(self.name, service, backoff_s))
        self.state_path = folder / "state" / f"{self.name}.json"
        self.up = subprocess.Popen([sys.executable, "-m", "cli.main", "up", str(path)], env=self.env,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.pids: set[int] = set()

    def state(self) -> dict[str, Any] | None:
        """The supervisor's state file, None while it is missing or being replaced."""
        try:
            return json.loads(self.state_path.read_text())
        except (OSError, json.JSONDecodeError):
            return None

    def pid_of(self, name: str) -> int | None:
        """The pid the state file gives service ``name`` (``router`` included)."""
        state = self.state()
        pid = next((s["pid"] for s in state["services"] if s["name"] == name), None) if state else None
        if pid:
            self.pids.add(pid)
        return pid

    def started(self) -> dict[str, Any] | None:
        """Wait for the state file to name the endpoint and a pid for every process."""
        def ready() -> bool:
            state = self.state()
            return bool(state and state.get("endpoint") and all(s["pid"] for s in state["services"]))
        if _wait(ready) is None:
            return None
        state = self.state()
        assert state is not None
        self.pids |= {s["pid"] for s in state["services"]}
        return state

    def running(self) -> list[int]:
        """Pids this composition ever had that are still alive."""
        return sorted(pid for pid in self.pids if pid_alive(pid))

    def close(self) -> None:
        """Stop ``cogmap up`` (SIGINT, then SIGKILL) and kill any of its processes still alive."""
        if self.up.poll() is None:
            self.up.send_signal(signal.SIGINT)
            try:
                self.up.wait(10)
            except subprocess.TimeoutExpired:
                self.up.kill()
                self.up.wait(5)
        for pid in self.running():
            os.kill(pid, signal.SIGKILL)


def measure_restart(folder: Path, service: str, trials: int, backoff_s: float) -> dict[str, Any]:
    """Kill the service ``trials`` times with SIGKILL; how long until it is back, per trial."""
    comp = Composition(folder, service, backoff_s, "restart")
    out: list[dict[str, Any]] = []
    try:
        state = comp.started()
        if state is None:
            return {"error": "the composition did not start", "trials": out}
        with ZenohBus.open(client_settings(state["endpoint"], connect_timeout_ms=5000), robot_id="tb3") as bus:
            if _wait(lambda: service in bus.alive_services()) is None:
                return {"error": f"{service} never came alive", "trials": out}
            for trial in range(trials):
                old = comp.pid_of(service)
                assert old is not None
                t0 = time.monotonic()
                os.kill(old, signal.SIGKILL)
                respawn = _wait(lambda old=old: comp.pid_of(service) not in (None, old))
                alive = _wait(lambda: service in bus.alive_services()) if respawn is not None else None
                back = None if alive is None else time.monotonic() - t0
                backoff = min(backoff_s * 2**trial, 5.0)
                out.append({"respawn_s": _round(respawn), "alive_s": _round(back), "backoff_s": backoff,
                            "overhead_s": _round(None if back is None else back - backoff)})
    finally:
        comp.close()
    alive = [t["alive_s"] for t in out]
    return {"trials": out, "alive_s_max": None if None in alive or not alive else max(alive),
            "orphans": len(comp.running())}


def measure_stop(folder: Path, service: str, how: str) -> dict[str, Any]:
    """Stop a started composition by ``how`` (``down``, ``sigint``, ``sigterm``); seconds until it has."""
    comp = Composition(folder, service, 0.2, how)
    try:
        if comp.started() is None:
            return {"seconds": None, "error": "the composition did not start"}
        t0 = time.monotonic()
        if how == "down":
            subprocess.run([sys.executable, "-m", "cli.main", "down", comp.name, "--timeout", str(WAIT_S)],
                           env=comp.env, capture_output=True, timeout=WAIT_S + 10)
        else:
            comp.up.send_signal(signal.SIGINT if how == "sigint" else signal.SIGTERM)
            try:
                comp.up.wait(WAIT_S)
            except subprocess.TimeoutExpired:
                return {"seconds": None, "error": f"cogmap up still runs {WAIT_S} s after {how}"}
        seconds = time.monotonic() - t0
        gone = _wait(lambda: not comp.running(), timeout_s=5.0)
        return {"seconds": _round(seconds), "all_gone_s": _round(None if gone is None else seconds + gone)}
    finally:
        comp.close()
        orphans = comp.running()
        if orphans:
            sys.stderr.write(f"cogmap bench runtime: killed leftover pids {orphans}\n")


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 3)


def run(*, service: str = "motion", trials: int = 3, backoff_s: float = 0.2) -> dict[str, Any]:
    """All measurements, as one JSON-able dict."""
    with tempfile.TemporaryDirectory(prefix="cogmap-bench-runtime-") as tmp:
        folder = Path(tmp)
        restart = measure_restart(folder, service, trials, backoff_s)
        stops = {how: measure_stop(folder, service, how) for how in ("down", "sigint", "sigterm")}
    stop = {f"{how}_s": r["seconds"] for how, r in stops.items()}
    gone = [r.get("all_gone_s") for r in stops.values()]
    stop["all_gone_s_max"] = None if None in gone else max(g for g in gone if g is not None)
    errors = [r["error"] for r in (restart, *stops.values()) if "error" in r]
    measured = {"restart_alive_s_max": restart.get("alive_s_max"), **{k: stop[k] for k in ("down_s", "sigint_s",
                                                                                             "sigterm_s")}}
    met = not errors and restart.get("orphans") == 0 and all(
        measured[k] is not None and measured[k] <= limit for k, limit in TARGETS.items())
    return {"service": service, "restart": restart, "stop": stop, "errors": errors, "targets": TARGETS,
            "met": met}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object."""
    parser = argparse.ArgumentParser(prog="cogmap bench runtime", description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON (always on; accepted for uniformity)")
    parser.add_argument("--service", choices=SERVICES, default="motion", help="the service to kill and stop")
    parser.add_argument("--trials", type=int, default=3, help="SIGKILLs in a row (back-off doubles each time)")
    parser.add_argument("--backoff", type=float, default=0.2, help="the composition's backoff_initial_s, s")
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials must be at least 1")
    sys.stdout.write(json.dumps(run(service=args.service, trials=args.trials, backoff_s=args.backoff),
                                indent=1) + "\n")
    return 0
