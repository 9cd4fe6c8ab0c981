"""The supervisor: start a composition's router and services as OS processes, keep them alive, stop them.

``cogmap up compose/sim.toml`` runs one in the foreground until Ctrl-C or SIGTERM; ``cogmap ps``
reads the state files of running supervisors; ``cogmap down [NAME]`` asks one to stop.

Each child gets its own session (Ctrl-C reaches only the supervisor, which stops children in order)
and ``PR_SET_PDEATHSIG`` so that it dies with a killed supervisor: no orphan processes. A crashed
child is restarted with exponential back-off up to ``max_restarts``; its count resets after
``reset_after_s`` of healthy uptime. State is written atomically to
``$COGMAP_STATE_DIR/<name>.json`` (default ``~/.local/state/cogmap``) on every change.

Watchdog: every service gets a pipe (``COGMAP_HEARTBEAT_FD``) on which its loop writes a beat with
each ``Health``. A service whose beats stop for ``watchdog_s`` (a handler that never returns, a
stopped process) is killed and restarted like a crashed one, and ``cogmap ps`` says why. A service
that exits with ``EXIT_FAILED`` (it stopped on a fatal error, e.g. a full disk, and sent the reason
down its pipe) is not restarted: its state is ``failed`` with that reason.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from runtime.child import Child, pid_alive
from runtime.compose import Compose
from runtime.files import write_atomic, write_json_atomic
from runtime.security import (
    OPERATOR,
    Credentials,
    make_certificates,
    make_credentials,
    router_security_config,
)
from runtime.settings import parse_value, set_dotted
from runtime.zconfig import ZenohSettings
from schemas.errors import EXIT_FAILED, ConfigError

log = logging.getLogger(__name__)

STOP_GRACE_S = 2.0


def state_dir() -> Path:
    """Where supervisors write their state files."""
    env = os.environ.get("COGMAP_STATE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "cogmap"


class Supervisor:
    """Runs a composition: the router (optional) and each enabled service as its own process.

    Args:
        compose: The composition.
        connect: Join a router that runs elsewhere instead of starting one.
        run_dir: Folder for logs (default ``<state dir>/<name>/``).
        extra_args: Extra command-line arguments per service name (e.g. ``--set`` overrides).
    """

    def __init__(self, compose: Compose, *, connect: str | None = None, run_dir: Path | None = None,
                 extra_args: dict[str, list[str]] | None = None, python: str = sys.executable):
        self.compose = compose
        self.connect = connect
        self.run_dir = run_dir or state_dir() / compose.name
        self.state_path = state_dir() / f"{compose.name}.json"
        self.request_path = state_dir() / f"{compose.name}.request.json"
        self.extra_args = extra_args or {}
        self.python = python
        self.endpoint: str | None = connect
        self.tls_endpoint: str | None = None
        self.credentials: Credentials | None = None
        self.certificates: dict[str, str] | None = None
        self.router: Child | None = None
        self.children: dict[str, Child] = {}
        self.stop_event = threading.Event()
        self._lock = threading.Lock()

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self, *, router_timeout_s: float = 10.0) -> None:
        """Start the router (unless connecting elsewhere), then every enabled service."""
        if self.state_path.exists():
            old = json.loads(self.state_path.read_text() or "{}")
            if old.get("supervisor_pid") and old["supervisor_pid"] != os.getpid() and pid_alive(old["supervisor_pid"]):
                raise ConfigError(
                    f"composition {self.compose.name!r} is already running (supervisor pid {old['supervisor_pid']}); "
                    f"'cogmap down {self.compose.name}' first or choose another name"
                )
        security = self.compose.security
        if security.enabled:
            names = [n for n, e in self.compose.services.items() if e.enabled]
            self.credentials = make_credentials(names, self.run_dir / "secrets")
            if security.tls:
                self.certificates = make_certificates(self.run_dir / "tls", hosts=security.tls_hosts)
        if self.connect is None and self.compose.router.enabled:
            self._start_router(router_timeout_s)
        elif self.endpoint is None:
            raise ConfigError("the composition has no router: pass --connect ENDPOINT")
        for name, entry in self.compose.services.items():
            if not entry.enabled:
                continue
            env = self._service_env(name)
            child = Child(name=name, argv=self._service_argv(name), policy=self.compose.restart_of(name),
                          log_path=self.run_dir / "logs" / f"{name}.log", env=env, heartbeat=True)
            self.children[name] = child
            child.start()
            log.info("started %s (pid %s)", name, child.pid)
        self.write_state()

    def _start_router(self, timeout_s: float) -> None:
        spec = self.compose.router
        out_path = self.run_dir / "logs" / "router.endpoint"
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.unlink(missing_ok=True)
        config = dict(spec.config)
        listen = list(spec.listen)
        if self.credentials is not None:
            names = [n for n, e in self.compose.services.items() if e.enabled]
            publishes = {n: e.publishes for n, e in self.compose.services.items() if e.publishes}
            config.update(router_security_config(
                self.compose.robot_id, names, self.credentials, tls=self.certificates, publishes=publishes,
                robot_of={n: self.compose.robot_of(n) for n in names},
                service_of={n: self.compose.bus_name_of(n) for n in names}))
        if self.certificates is not None:
            listen.append("tls/127.0.0.1:0")
        config_file = self.run_dir / "secrets" / "router.json"  # the router's password: never in argv
        config_file.parent.mkdir(parents=True, exist_ok=True)
        os.chmod(config_file.parent, 0o700)
        write_atomic(config_file, json.dumps(config).encode(), mode=0o600)
        argv = [self.python, "-m", "runtime.router", "--config-file", str(config_file)]
        for ep in spec.connect:
            argv += ["--connect", ep]
        head = len(argv)
        for ep in listen:
            argv += ["--listen", ep]
        self.router = Child(name="router", argv=argv, policy=self.compose.restart,
                            log_path=self.run_dir / "logs" / "router.log",
                            env={"COGMAP_ROUTER_ENDPOINT_FILE": str(out_path)})
        self.router.start()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if out_path.exists() and out_path.read_text().strip():
                endpoints = out_path.read_text().split()
                self.endpoint = next((e for e in endpoints if e.startswith("tcp/")), endpoints[0])
                self.tls_endpoint = next((e for e in endpoints if e.startswith("tls/127.0.0.1:")),
                                         next((e for e in endpoints if e.startswith("tls/")), None))
                break
            if self.router.proc is not None and self.router.proc.poll() is not None:
                raise ConfigError(f"the router exited at start (see {self.router.log_path})")
            time.sleep(0.02)
        else:
            raise ConfigError(f"the router did not report its endpoint within {timeout_s} s")
        # A restarted router must come back on the same ports, even when the file said port 0.
        fixed = []
        for ep in listen:
            if ep.endswith(":0"):
                prefix = ep[:-1]
                ep = next((e for e in endpoints if e.startswith(prefix)), ep)
            fixed += ["--listen", ep]
        self.router.argv = argv[:head] + fixed
        log.info("router listening on %s (pid %s)", self.endpoint, self.router.pid)

    def _service_argv(self, name: str) -> list[str]:
        entry = self.compose.services[name]
        assert self.endpoint is not None
        argv = [self.python, "-m", self.compose.module_of(name), "--connect", self.endpoint,
                "--robot-id", self.compose.robot_of(name), "--params-json", json.dumps(self.compose.params_of(name))]
        if self.credentials is not None:
            argv += ["--user", name]
        elif entry.user:
            argv += ["--user", entry.user]  # its password goes by environment (_service_env), never in argv
        return argv + entry.args + self.extra_args.get(name, [])

    def _service_env(self, name: str) -> dict[str, str]:
        """A service's password, by environment: argv is readable by every user in ``/proc``."""
        if self.credentials is not None:
            return {"COGMAP_ZENOH_PASSWORD": self.credentials.password(name)}
        entry = self.compose.services[name]
        return {"COGMAP_ZENOH_PASSWORD": entry.password or ""} if entry.user else {}

    def client_settings(self) -> ZenohSettings:
        """How a tool of this composition (harness, monitor) connects: as the operator when secure."""
        assert self.endpoint is not None
        if self.credentials is None:
            return ZenohSettings(mode="client", connect=[self.endpoint])
        return ZenohSettings(mode="client", connect=[self.endpoint], user=OPERATOR,
                             password=self.credentials.password(OPERATOR))

    def poll(self) -> None:
        """Reap exited children and restart them per policy (call regularly); serve hand-over requests."""
        changed = self._serve_requests()
        now = time.time()
        for child in ([self.router] if self.router else []) + list(self.children.values()):
            with self._lock:
                changed |= self._poll_child(child, now)
        if changed:
            self.write_state()

    def _serve_requests(self) -> bool:
        """Stop the services named in the request file (``cogmap down NAME --service S``) for good.

        A service stopped this way is not restarted: another process (a remote module) takes over.
        """
        if not self.request_path.exists():
            return False
        try:
            request = json.loads(self.request_path.read_text())
        except (OSError, json.JSONDecodeError):
            return False
        finally:
            self.request_path.unlink(missing_ok=True)
        changed = False
        for name in request.get("stop_services", []):
            child = self.children.get(name)
            if child is None or child.proc is None:
                log.warning("hand-over request for unknown service %r ignored", name)
                continue
            with self._lock:
                proc = child.proc
                child.policy = child.policy.model_copy(update={"policy": "never"})
                if proc.poll() is None:
                    proc.terminate()
                    try:
                        proc.wait(STOP_GRACE_S)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait(1.0)
                child.state = "handed-over"
                child.exit_code = proc.returncode
            log.info("stopped %s on request: another process may take over", name)
            changed = True
        return changed

    def _poll_child(self, child: Child, now: float) -> bool:
        if child.state == "running" and child.proc is not None:
            child.read_beats(now)
            code = child.proc.poll()
            if code is None:
                if child.failures and now - child.started_at > child.policy.reset_after_s:
                    child.failures = 0
                return self._watchdog(child, now)
            child.read_beats(now)
            child.exit_code = code
            if code == EXIT_FAILED:
                child.state = "failed"
                child.reason = child.failure or f"stopped on a fatal error (exit code {code}; see {child.log_path})"
                log.error("%s stopped on a fatal error and is not restarted: %s", child.name, child.reason)
                return True
            wants = child.policy.policy == "always" or (child.policy.policy == "on-failure" and code != 0)
            if not wants or self.stop_event.is_set():
                child.state = "exited"
                log.info("%s exited with %s", child.name, code)
                return True
            if not child.reason.startswith("watchdog"):
                child.reason = f"exited with code {code}"
            else:
                child.reason += f"; exited with code {code}"
            if child.failures >= child.policy.max_restarts:
                child.state = "failed"
                child.reason = f"{child.name} exited with {code} {child.failures + 1} times (see {child.log_path})"
                log.error("%s exited with %s and has failed %d times: giving up", child.name, code, child.failures)
                return True
            delay = min(child.policy.backoff_initial_s * (2 ** child.failures), child.policy.backoff_max_s)
            child.failures += 1
            child.state = "backoff"
            child.next_start_at = now + delay
            log.warning("%s exited with %s; restarting in %.1f s", child.name, code, delay)
            return True
        if child.state == "backoff" and now >= child.next_start_at and not self.stop_event.is_set():
            child.restarts += 1
            child.start()
            log.info("restarted %s (pid %s, restart %d)", child.name, child.pid, child.restarts)
            return True
        return False

    def _watchdog(self, child: Child, now: float) -> bool:
        """Kill a running service whose beats stopped for ``watchdog_s`` (it is then restarted as crashed)."""
        limit = child.policy.watchdog_s
        if not child.heartbeat or limit <= 0 or child.last_beat is None or child.proc is None:
            return False
        silent = now - child.last_beat
        if silent < limit:
            return False
        child.reason = (f"watchdog: no health for {silent:.0f} s (a handler that does not return, or a stopped "
                        f"process); killed")
        log.error("%s: %s", child.name, child.reason)
        try:
            os.killpg(child.proc.pid, signal.SIGKILL)
        except OSError:
            child.proc.kill()
        child.last_beat = None
        return True

    def failure(self) -> str | None:
        """The reason of the first child that stopped on a fatal error (or gave up restarting), if any."""
        for child in ([self.router] if self.router else []) + list(self.children.values()):
            if child.state == "failed":
                return child.reason or f"{child.name} failed (see {child.log_path})"
        return None

    def stop(self) -> None:
        """SIGTERM every service, then the router; SIGKILL what is left after the grace time."""
        self.stop_event.set()
        groups = [list(self.children.values())] + ([[self.router]] if self.router else [])
        for group in groups:
            procs = [(c.name, c.proc) for c in group if c.proc is not None and c.proc.poll() is None]
            for _name, proc in procs:
                proc.terminate()
            deadline = time.monotonic() + STOP_GRACE_S / len(groups)
            for name, proc in procs:
                try:
                    proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    log.info("%s did not stop on SIGTERM within the grace time: killing it", name)
                    proc.kill()
                    proc.wait(1.0)
            for c in group:
                if c.state != "failed":
                    c.state = "stopped"
                c.read_beats(time.time())
                c._close_beats()
        self.write_state(final=True)

    def run_forever(self, stop: threading.Event, *, period_s: float = 0.1) -> None:
        """Supervise until ``stop`` is set, then stop everything."""
        try:
            while not stop.wait(period_s):
                self.poll()
        finally:
            self.stop()

    # -- state -----------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """The composition's state, as ``cogmap ps --json`` shows it."""
        children = ([self.router] if self.router else []) + list(self.children.values())
        return {
            "name": self.compose.name, "robot_id": self.compose.robot_id, "supervisor_pid": os.getpid(),
            "endpoint": self.endpoint, "tls_endpoint": self.tls_endpoint, "run_dir": str(self.run_dir),
            "router_connect": list(self.compose.router.connect) if self.router is not None else [],
            "secure": self.credentials is not None,
            "users_file": str(self.credentials.users_file) if self.credentials else None,
            "ca_certificate": self.certificates["ca_cert"] if self.certificates else None,
            "services": [c.describe() for c in children], "updated_at": time.time(),
        }

    def write_state(self, *, final: bool = False) -> None:
        """Write the state file (removed when the composition has stopped)."""
        if final:
            self.state_path.unlink(missing_ok=True)
            return
        write_json_atomic(self.state_path, self.status())

    def __enter__(self) -> Supervisor:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def running_compositions() -> list[dict[str, Any]]:
    """States of the compositions whose supervisor is alive; stale files are removed."""
    out = []
    directory = state_dir()
    for path in sorted(directory.glob("*.json")) if directory.is_dir() else []:
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if not pid_alive(int(data.get("supervisor_pid", 0) or 0)):
            path.unlink(missing_ok=True)
            continue
        now = time.time()
        for svc in data.get("services", []):
            svc["uptime_s"] = round(now - svc["started_at"], 1) if svc.get("state") == "running" else 0.0
        out.append(data)
    return out


def parse_service_sets(items: Sequence[str]) -> dict[str, list[str]]:
    """``--set SERVICE.KEY=VALUE`` items as each service's extra ``--set KEY=VALUE`` arguments.

    Raises:
        ConfigError: an item is not of that form.
    """
    extra: dict[str, list[str]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        service, dot, rest = key.partition(".")
        if not sep or not dot:
            raise ConfigError(f"--set expects SERVICE.KEY=VALUE, got {item!r}")
        extra.setdefault(service, []).extend(["--set", f"{rest}={value}"])
    return extra


__all__ = ["Supervisor", "parse_service_sets", "parse_value", "pid_alive", "running_compositions", "set_dotted",
           "state_dir"]
