"""``cogmap up``, ``cogmap ps`` and ``cogmap down``: run, list and stop compositions.

The supervisor itself is plumbing (``runtime.supervisor``); these are its command-line front ends.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from runtime.compose import load_compose
from runtime.files import write_json_atomic
from runtime.supervisor import Supervisor, parse_service_sets, pid_alive, running_compositions, state_dir
from schemas.errors import ConfigError

log = logging.getLogger(__name__)


def main_up(argv: Sequence[str]) -> int:
    """``cogmap up``: run a composition in the foreground until Ctrl-C or SIGTERM."""
    parser = argparse.ArgumentParser(
        prog="cogmap up", description="Start the router and every service of a compose file as OS processes, "
        "restart crashed ones with back-off, and stop everything on Ctrl-C or SIGTERM.")
    parser.add_argument("compose", help="compose TOML file, or the name of one in compose/ (e.g. sim)")
    parser.add_argument("--connect", metavar="ENDPOINT",
                        help="join the services to a router that runs elsewhere instead of starting one")
    parser.add_argument("--name", help="composition name (default: the file's name field)")
    parser.add_argument("--only", action="append", metavar="SERVICE", help="start only these services")
    parser.add_argument("--set", action="append", default=[], metavar="SERVICE.KEY=VALUE",
                        help="override a service parameter, e.g. --set simulator.world=warehouse_mini")
    parser.add_argument("--tls-host", action="append", default=[], metavar="NAME",
                        help="secure profile with TLS: a host name or IP address the router's certificate also "
                        "names (besides localhost, 127.0.0.1), the one a remote module dials; repeatable")
    parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                        help="another endpoint for the router, e.g. tls/0.0.0.0:7449 so that remote modules can "
                        "reach it (the composition's own endpoints are loopback only); repeatable")
    parser.add_argument("--router-connect", action="append", default=[], metavar="ENDPOINT",
                        help="link the composition's router to another router, router to router, e.g. "
                        "tcp/ROBOT_HOST:7447 where the rest of the robot runs (compose/offboard.toml); "
                        "re-dialled while unreachable; repeatable")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s supervisor %(levelname)s %(message)s")
    try:
        if args.router_connect and args.connect:
            raise ConfigError("--router-connect links the composition's own router to another one; with --connect "
                              "the composition has no router of its own: use one or the other")
        compose = load_compose(args.compose)
        if args.tls_host:
            if not (compose.security.enabled and compose.security.tls):
                raise ConfigError("--tls-host needs a composition with [security] enabled = true, tls = true "
                                  "(e.g. compose/secure.toml)")
            compose = compose.model_copy(update={"security": compose.security.model_copy(
                update={"tls_hosts": [*compose.security.tls_hosts, *args.tls_host]})})
        if args.listen or args.router_connect:
            compose = compose.model_copy(update={"router": compose.router.model_copy(
                update={"listen": [*compose.router.listen, *args.listen],
                        "connect": [*compose.router.connect, *args.router_connect]})})
        if args.name:
            compose = compose.model_copy(update={"name": args.name})
        if args.only:
            unknown = set(args.only) - set(compose.services)
            if unknown:
                raise ConfigError(f"--only: unknown service(s) {sorted(unknown)}; have {sorted(compose.services)}")
            for name, entry in compose.services.items():
                compose.services[name] = entry.model_copy(update={"enabled": name in args.only})
        sup = Supervisor(compose, connect=args.connect, extra_args=parse_service_sets(args.set))
        stop = threading.Event()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
        sup.start()
    except ConfigError as exc:
        log.error("%s", exc)
        return 2
    log.info("composition %r up on %s; Ctrl-C to stop", compose.name, sup.endpoint)
    sup.run_forever(stop)
    log.info("composition %r stopped", compose.name)
    return 0


def main_ps(argv: Sequence[str]) -> int:
    """``cogmap ps``: list the services of running compositions."""
    parser = argparse.ArgumentParser(prog="cogmap ps", description="List each service of the running "
                                     "compositions (cogmap up and cogmap explore) with pid, state, restarts, uptime "
                                     "and the reason of the last restart or failure (a crash, the watchdog, a "
                                     "fatal error).")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    comps = running_compositions()
    if args.json:
        sys.stdout.write(json.dumps(comps, indent=1) + "\n")
        return 0
    if not comps:
        sys.stdout.write("no running composition\n")
        return 0
    for comp in comps:
        links = f"  linked to {','.join(comp['router_connect'])}" if comp.get("router_connect") else ""
        sys.stdout.write(f"{comp['name']}  robot={comp['robot_id']}  router={comp['endpoint']}{links}  "
                         f"supervisor pid={comp['supervisor_pid']}\n")
        sys.stdout.write(f"  {'SERVICE':<12} {'PID':>7} {'STATE':<8} {'RESTARTS':>8} {'UPTIME':>9}  LAST REASON\n")
        for svc in comp["services"]:
            sys.stdout.write(f"  {svc['name']:<12} {svc['pid'] or '-':>7} {svc['state']:<8} "
                             f"{svc['restarts']:>8} {svc['uptime_s']:>8.1f}s  {svc.get('reason') or ''}\n")
    return 0


def main_down(argv: Sequence[str]) -> int:
    """``cogmap down``: ask a running composition's supervisor to stop, and wait for it."""
    parser = argparse.ArgumentParser(prog="cogmap down", description="Stop a running composition "
                                     "(all of them if there is only one and no NAME is given).")
    parser.add_argument("name", nargs="?", help="composition name (see cogmap ps)")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait before giving up")
    parser.add_argument("--service", action="append", metavar="SERVICE",
                        help="stop only this service, for good (a remote module takes over); repeatable")
    args = parser.parse_args(argv)
    comps = running_compositions()
    if args.name:
        comps = [c for c in comps if c["name"] == args.name]
    if not comps:
        sys.stderr.write(f"cogmap down: no running composition{' named ' + args.name if args.name else ''}\n")
        return 1
    if args.service:
        if len(comps) > 1:
            sys.stderr.write("cogmap down: several compositions are running; name one\n")
            return 2
        return _hand_over(comps[0], args.service, timeout_s=args.timeout)
    if len(comps) > 1 and not args.name:
        sys.stderr.write(f"cogmap down: several are running ({', '.join(c['name'] for c in comps)}); name one\n")
        return 2
    for comp in comps:
        os.kill(comp["supervisor_pid"], signal.SIGTERM)
        deadline = time.monotonic() + args.timeout
        while pid_alive(comp["supervisor_pid"]) and time.monotonic() < deadline:
            time.sleep(0.05)
        if pid_alive(comp["supervisor_pid"]):
            sys.stderr.write(f"cogmap down: {comp['name']} did not stop within {args.timeout} s\n")
            return 1
        sys.stdout.write(f"stopped {comp['name']}\n")
    return 0


def _hand_over(comp: dict[str, Any], services: list[str], *, timeout_s: float) -> int:
    known = {s["name"] for s in comp["services"]} - {"router"}
    unknown = set(services) - known
    if unknown:
        sys.stderr.write(f"cogmap down: {comp['name']} has no service {sorted(unknown)}; it has {sorted(known)}\n")
        return 2
    write_json_atomic(state_dir() / f"{comp['name']}.request.json", {"stop_services": services})
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        states = _service_states(comp["name"])
        if all(states.get(s) == "handed-over" for s in services):
            sys.stdout.write(f"stopped {', '.join(services)} of {comp['name']}; it will not be restarted\n")
            return 0
        time.sleep(0.05)
    sys.stderr.write(f"cogmap down: {comp['name']} did not stop {services} within {timeout_s} s\n")
    return 1


def _service_states(name: str) -> dict[str, str]:
    for comp in running_compositions():
        if comp["name"] == name:
            return {s["name"]: s["state"] for s in comp["services"]}
    return {}


