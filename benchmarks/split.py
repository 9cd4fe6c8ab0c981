"""``cogmap bench split``: one robot over two hosts linked router to router, and a cut of that link.

It explores a world twice with the same seed. Once on one host (``compose/sim.toml``, loopback),
once split over two network namespaces joined by a veth pair, as two hosts on a LAN would be:

- the *robot* namespace (``10.77.1.1``) runs ``cogmap explore --compose onboard --listen
  tcp/10.77.1.1:7447``: its router, the simulator, perception, motion and the evaluator;
- the *server* namespace (``10.77.1.2``) runs ``cogmap up compose/offboard.toml --router-connect
  tcp/10.77.1.1:7447``: its own router, linked to the robot's router to router, and the robot's
  belief and planner, which join only that router (so all their traffic crosses the link).

At decision ``--cut-at`` the link is cut for ``--cut-s`` seconds (``ip link set va down``, then
``up``). What the run knew right before the cut is compared **by identity** with what it knows
once it decides again, as ``cogmap bench chaos`` does (``evaluation/chaos.py``: every place id with
its pose from the belief's ``MapSnapshot``, every view id with the SHA-256 of its data from
perception's ``ViewDigests``); and the split run is compared with the one-host run: coverage, and
decision by decision and tick by tick (``benchmarks/determinism.py``'s signature).

Everything happens inside a private user and network namespace (``unshare -rn``): the addresses
exist only there, nothing of the machine's own network is touched or addressed. It needs root or
unprivileged user namespaces; where namespaces are not allowed it says so and exits with 2.

Prints one JSON object. Targets (issue 18): ``same_coverage`` (split within ``COVERAGE_NOISE`` of
one host) and ``cut.lost_total`` 0 (the cut costs no place and no view), with no decision reaching
the robot's host while the link was down (``cut.decisions_during_cut`` 0, counted from
``IN_FLIGHT_S`` after the cut: it was really cut).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.determinism import first_difference, signature
from evaluation.chaos import Chaos, Identity, losses
from evaluation.explore import add_run_args, run_exploration
from evaluation.harness import Harness
from evaluation.report import load_record
from runtime.bus import Closeable
from runtime.child import die_with_parent
from runtime.supervisor import Supervisor
from schemas.planner import Decision

REPO = Path(__file__).resolve().parents[1]
ROBOT_IP, SERVER_IP, PORT = "10.77.1.1", "10.77.1.2", 7447
ROBOT_DEV, SERVER_DEV = "va", "vb"
REMOTE = ("belief", "planner")
IN_FLIGHT_S = 0.5
"""A decision that reaches the robot's host this soon after the cut was on its way before it (not counted)."""
COVERAGE_NOISE = 0.01
"""Coverage difference still "the same run": what ``test_stalls`` allows after a 10 s freeze of a service."""
RUN_KEYS = ("steps", "places", "views", "coverage_fraction", "distance_m", "interventions", "stall_kicks",
            "recovery_missions", "finished", "wall_s")


def namespaces_refused() -> str | None:
    """Why this machine cannot build the test hosts (a private network namespace with a nested one), or None."""
    for tool, package in (("unshare", "util-linux"), ("ip", "iproute2")):
        if shutil.which(tool) is None:
            return f"{tool} ({package}) is not installed"
    probe = ["unshare", "-rn", "sh", "-c", "ip link add t0 type veth peer name t1 && unshare -n true"]
    try:
        proc = subprocess.run(probe, capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"'{' '.join(probe)}' failed: {exc}"
    if proc.returncode != 0:
        return (f"network namespaces are not allowed here ('{' '.join(probe)}' exited with {proc.returncode}: "
                f"{proc.stderr.strip() or 'no message'}); run as root or allow unprivileged user namespaces")
    return None


def _ip(*argv: str) -> None:
    subprocess.run(["ip", *argv], check=True, capture_output=True, timeout=10)


@dataclass
class LinkCut:
    """Cut the link at a decision for ``cut_s`` seconds, and measure what the run lost (the ``during`` hook)."""

    device: str
    at_step: int
    cut_s: float
    before: Identity | None = None
    after: Identity | None = None
    cut_at: float | None = None
    restored_at: float | None = None
    steps_at_cut: int = 0
    decisions_during_cut: int | None = None
    alive_late_in_cut: list[str] | None = None
    resumed_after_s: float | None = None
    lost: dict[str, int] | None = None
    arrivals: list[float] = field(default_factory=list)
    _watch: Closeable | None = None

    def __call__(self, harness: Harness, supervisor: Supervisor) -> None:
        """One turn of the harness loop."""
        now = time.monotonic()
        if self._watch is None:  # when each decision reaches the robot's host (the harness counts them later)
            self._watch = harness.bus.subscribe(Decision, lambda _d: self.arrivals.append(time.monotonic()),
                                                lambda _k, _e: None)
        if self.cut_at is None:
            if harness.done_reason or harness.record.steps < self.at_step:
                return
            before = Chaos.identity(harness)
            if before is None:
                return  # the belief or perception did not answer: try at the next turn
            self.before, self.steps_at_cut = before, harness.record.steps
            _ip("link", "set", "dev", self.device, "down")
            self.cut_at = time.monotonic()
            return
        if self.restored_at is None:
            if self.alive_late_in_cut is None and now - self.cut_at >= self.cut_s - 1.5:
                self.alive_late_in_cut = sorted(harness.bus.alive_services())  # what the robot's router still knows
            if time.monotonic() - self.cut_at < self.cut_s:
                return
            since = self.cut_at + IN_FLIGHT_S
            self.decisions_during_cut = sum(1 for t in self.arrivals if t > since)
            _ip("link", "set", "dev", self.device, "up")
            self.restored_at = time.monotonic()
            self.steps_at_cut = harness.record.steps
            return
        if self.lost is not None:
            return
        if harness.record.steps > self.steps_at_cut and self.resumed_after_s is None:
            self.resumed_after_s = round(now - self.restored_at, 3)
        if self.resumed_after_s is None and not harness.done_reason:
            return
        after = Chaos.identity(harness)
        if after is not None:
            self.after, self.lost = after, losses(self.before or after, after)
            self._watch.undeclare()

    def report(self) -> dict[str, Any]:
        """When the cut was made, whether the run went on, and what it lost by identity."""
        lost = self.lost or {}
        return {
            "made": self.cut_at is not None, "restored": self.restored_at is not None,
            "at_step": self.at_step if self.cut_at is not None else None, "cut_s": self.cut_s,
            "wall_cut_s": round(self.restored_at - self.cut_at, 3) if self.cut_at and self.restored_at else None,
            "decisions_during_cut": self.decisions_during_cut, "alive_late_in_cut": self.alive_late_in_cut,
            "resumed_after_s": self.resumed_after_s, "measured": self.lost is not None,
            "places_before": len(self.before.places) if self.before else None,
            "views_before": len(self.before.views) if self.before else None,
            "places_after": len(self.after.places) if self.after else None,
            "views_after": len(self.after.views) if self.after else None,
            **lost, "lost_total": sum(lost.values()) if self.lost is not None else None,
        }


def _wait_for_own_namespace(pid: int, timeout_s: float = 10.0) -> None:
    """Wait until process ``pid`` is in a network namespace of its own (``unshare -n`` has run)."""
    mine = os.readlink("/proc/self/ns/net")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if os.readlink(f"/proc/{pid}/ns/net") != mine:
                return
        except OSError:
            pass
        time.sleep(0.02)
    raise RuntimeError(f"process {pid} did not enter its own network namespace within {timeout_s} s")


def _offboard_argv(args: argparse.Namespace, out: Path) -> list[str]:
    """``cogmap up compose/offboard.toml`` with the parameters ``build_compose`` gives the belief and planner."""
    state = (out / "state").resolve()
    sets = [f"planner.seed={args.seed}", f"planner.strategy={args.planner}", f"planner.state_dir={state / 'planner'}",
            f"belief.checkpoint_dir={state / 'belief'}"]
    sets += [s for s in args.set if s.split(".", 1)[0] in REMOTE]
    argv = [sys.executable, "-m", "cli.main", "up", str(REPO / "compose" / "offboard.toml"),
            "--router-connect", f"tcp/{ROBOT_IP}:{PORT}"]
    for item in sets:
        argv += ["--set", item]
    return argv


def inner(args: argparse.Namespace) -> dict[str, Any]:
    """The split run, inside the private namespace (the robot's host): build the server's, run, cut."""
    out = args.out / "split"
    out.mkdir(parents=True, exist_ok=True)
    _ip("link", "set", "lo", "up")
    _ip("link", "add", ROBOT_DEV, "type", "veth", "peer", "name", SERVER_DEV)
    _ip("addr", "add", f"{ROBOT_IP}/24", "dev", ROBOT_DEV)
    _ip("link", "set", ROBOT_DEV, "up")
    server_env = {**os.environ, "COGMAP_STATE_DIR": str((out / "server_state").resolve())}
    inside = (f"while ! ip link show {SERVER_DEV} >/dev/null 2>&1; do sleep 0.05; done; ip link set lo up; "
              f"ip addr add {SERVER_IP}/24 dev {SERVER_DEV}; ip link set {SERVER_DEV} up; exec \"$@\"")
    with (out / "server.log").open("wb") as log:
        server = subprocess.Popen(["unshare", "-n", "sh", "-c", inside, "server", *_offboard_argv(args, out)],
                                  cwd=REPO, env=server_env, stdout=log, stderr=subprocess.STDOUT,
                                  preexec_fn=die_with_parent)
    try:
        _wait_for_own_namespace(server.pid)
        _ip("link", "set", SERVER_DEV, "netns", str(server.pid))
        cut = LinkCut(ROBOT_DEV, args.cut_at, args.cut_s)
        robot_args = argparse.Namespace(**{**vars(args), "compose": "onboard",
                                           "listen": [f"tcp/{ROBOT_IP}:{PORT}"], "router_connect": []})
        metrics = run_exploration(robot_args, out / "robot", show_progress=False, during=cut)
        server_state = _read_json(out / "server_state" / "offboard.json")
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait(5)
    restarts = {s["name"]: s["restarts"] for s in (server_state or {}).get("services", [])}
    return {"run": {k: metrics.get(k) for k in RUN_KEYS}, "cut": cut.report(), "server_restarts": restarts,
            "server_router_connect": (server_state or {}).get("router_connect")}


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return dict(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError):
        return None


def compare(one: dict[str, Any], split: dict[str, Any], out: Path) -> dict[str, Any]:
    """The split run against the one-host run: coverage, and the first decision or pose where they part."""
    a, b = load_record(out / "one_host" / "state" / "harness.json"), load_record(
        out / "split" / "robot" / "state" / "harness.json")
    difference = first_difference(signature(a), signature(b)) if a is not None and b is not None else {
        "what": "record", "note": "a run left no record"}
    delta = round(split["run"]["coverage_fraction"] - one["coverage_fraction"], 4)
    cut = split["cut"]
    return {
        "coverage_one_host": one["coverage_fraction"], "coverage_split": split["run"]["coverage_fraction"],
        "coverage_delta": delta, "coverage_noise": COVERAGE_NOISE, "same_coverage": abs(delta) <= COVERAGE_NOISE,
        "identical_to_one_host": difference is None, "first_difference": difference,
        "cut_costs_nothing": bool(cut["measured"] and cut["lost_total"] == 0),
        "one_host": {k: one.get(k) for k in RUN_KEYS}, **split,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap bench split``: print the comparison JSON."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="cogmap bench split", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_args(parser)
    parser.set_defaults(world="warehouse_small", max_steps=120, max_wall_s=300.0)
    parser.add_argument("--cut-at", type=int, default=6, help="decision at which the link is cut (default 6)")
    parser.add_argument("--cut-s", type=float, default=5.0, help="how long the link stays down (default 5 s)")
    parser.add_argument("--out", type=Path, default=Path("runs/split"), help="report folders: OUT/one_host, OUT/split")
    parser.add_argument("--quick", action="store_true", help="warehouse_mini, cut at decision 4 (tests)")
    parser.add_argument("--json", action="store_true", help="print JSON (the default and only format)")
    parser.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.quick:
        args.world, args.cut_at = "warehouse_mini", 4
    if args.compose != "sim" or args.planner == "oracle" or args.listen or args.router_connect:
        parser.error("the split run builds its own compositions (sim, onboard and offboard) and links: "
                     "--compose, --listen, --router-connect and --planner oracle do not apply")
    if args.cut_s <= 0 or args.cut_at < 1:
        parser.error("--cut-s must be positive and --cut-at at least 1")
    args.out = args.out.resolve()
    if args.inner:
        sys.stdout.write(json.dumps(inner(args)) + "\n")
        return 0
    refused = namespaces_refused()
    if refused is not None:
        sys.stderr.write(f"cogmap bench split: error: {refused}\n")
        return 2
    one = run_exploration(args, args.out / "one_host", show_progress=False)
    inner_argv = ["unshare", "-rn", sys.executable, "-m", "benchmarks.split", *argv, "--inner", "--out", str(args.out)]
    proc = subprocess.run(inner_argv, cwd=REPO, capture_output=True, text=True, timeout=args.max_wall_s + 120)
    if proc.returncode != 0 or not proc.stdout.strip():
        sys.stderr.write(f"cogmap bench split: error: the split run failed (exit {proc.returncode}): "
                         f"{' '.join(proc.stderr.strip().splitlines()[-3:])}\n")
        return 1
    result = {"world": args.world, "seed": args.seed,
              **compare(one, json.loads(proc.stdout.strip().splitlines()[-1]), args.out)}
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
