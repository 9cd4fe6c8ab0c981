"""Secrets never travel in argv: every child's ``/proc/<pid>/cmdline`` during a secure run holds no password.

Before (issue 17, finding 6): the router's own password was in its ``--config-json`` argument and a
compose entry's password was passed as ``--password``: readable by any user in ``/proc``.
"""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from runtime.bus import ZenohBus
from runtime.compose import load_compose
from runtime.supervisor import Supervisor
from tests.integration.test_runtime import ECHO_COMPOSE, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]
SERVICES = {"simulator", "perception", "belief", "planner", "motion"}


@pytest.fixture
def state_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("COGMAP_STATE_DIR", str(tmp_path / "state"))
    return tmp_path / "state"


def process_tree(root_pids: list[int]) -> list[int]:
    """``root_pids`` and all their descendants (from ``/proc/*/stat``)."""
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    tree, frontier = set(root_pids), list(root_pids)
    while frontier:
        pid = frontier.pop()
        for child, parent in parents.items():
            if parent == pid and child not in tree:
                tree.add(child)
                frontier.append(child)
    return sorted(tree)


def cmdline(pid: int) -> str:
    return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")


def environ(pid: int) -> str:
    return Path(f"/proc/{pid}/environ").read_bytes().replace(b"\0", b"\n").decode(errors="replace")


def test_no_password_in_any_childs_command_line_during_a_secure_run(tmp_path, state_dir):
    compose = load_compose("secure")
    compose = compose.model_copy(update={
        "name": "secrets-test", "router": compose.router.model_copy(update={"listen": ["tcp/127.0.0.1:0"]})})
    sup = Supervisor(compose, run_dir=tmp_path / "run")
    stop = threading.Event()
    sup.start()
    runner = threading.Thread(target=sup.run_forever, args=(stop,))
    runner.start()
    try:
        with ZenohBus.open(sup.client_settings(), robot_id=compose.robot_id) as operator:
            assert wait_for(lambda: SERVICES <= operator.alive_services(), timeout=60), "the services came up"
        pids = process_tree([c.pid for c in [sup.router, *sup.children.values()] if c is not None and c.pid])
        assert len(pids) >= 6
        passwords = list(sup.credentials.passwords.values())
        for pid in pids:
            line = cmdline(pid)
            leaked = [p for p in passwords if p in line]
            assert not leaked, f"pid {pid} has a password in its command line: {line[:200]}"
        router_config = tmp_path / "run" / "secrets" / "router.json"
        assert router_config.stat().st_mode & 0o077 == 0, "the router's configuration file is private"
        assert sup.credentials.password("router") in router_config.read_text()
        for name in SERVICES:
            assert f"COGMAP_ZENOH_PASSWORD={sup.credentials.password(name)}" in environ(sup.children[name].pid)
    finally:
        stop.set()
        runner.join(20)


def test_a_compose_entrys_password_goes_by_environment(tmp_path, state_dir):
    compose = load_compose(ECHO_COMPOSE)
    entry = compose.services["echo"].model_copy(update={"user": "echo", "password": "hunter2-not-in-argv"})
    compose = compose.model_copy(update={"services": {"echo": entry}})
    with Supervisor(compose, run_dir=tmp_path / "run") as sup:
        pid = sup.children["echo"].pid
        assert "hunter2" not in cmdline(pid) and "--user echo" in cmdline(pid)
        assert "COGMAP_ZENOH_PASSWORD=hunter2-not-in-argv" in environ(pid)
