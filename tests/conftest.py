"""Shared fixtures: an in-process zenoh router on an ephemeral loopback port, and bus helpers.

Every zenoh config here uses explicit 127.0.0.1 endpoints with multicast scouting off.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import settings

# ci: the same examples on every run (a CI failure reproduces locally with HYPOTHESIS_PROFILE=ci), and the
# failing example's blob printed; dev: fresh random examples each run. .ci/run sets CI.
settings.register_profile("ci", derandomize=True, deadline=None, max_examples=60, print_blob=True)
settings.register_profile("dev", deadline=None, max_examples=40)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI") else "dev"))

REPO = Path(__file__).resolve().parent.parent
WORLDS = REPO.parent / "shared" / "worlds"


@pytest.fixture
def zrouter() -> Iterator[object]:
    """A zenoh router in this process on ``tcp/127.0.0.1:<free port>``; ``.endpoint`` for clients."""
    from runtime.router import Router

    with Router(["tcp/127.0.0.1:0"]) as router:
        yield router


@contextmanager
def client_bus(endpoint: str, robot_id: str = "tb3") -> Iterator[object]:
    """A ``ZenohBus`` client session connected to ``endpoint`` only."""
    from runtime.bus import ZenohBus
    from runtime.zconfig import client_settings

    with ZenohBus.open(client_settings(endpoint, connect_timeout_ms=5000), robot_id=robot_id) as bus:
        yield bus


@pytest.fixture
def bus_factory(zrouter):
    """Open client buses on the test router: ``with bus_factory() as bus: ...``."""
    return lambda robot_id="tb3": client_bus(zrouter.endpoint, robot_id)


@contextmanager
def service_thread(bus, spec, handler) -> Iterator[threading.Event]:
    """Run ``run_service`` in a thread until the block ends; yields once the service is declared."""
    from runtime.service import run_service

    stop = threading.Event()
    ready = threading.Event()
    thread = threading.Thread(target=run_service, args=(bus, spec, handler),
                              kwargs={"stop": stop, "ready": ready.set, "health_period_s": 0.2}, daemon=True)
    thread.start()
    assert ready.wait(10), "service did not come up"
    try:
        yield stop
    finally:
        stop.set()
        thread.join(5)


@contextmanager
def service_process(module: str, endpoint: str, *args: str) -> Iterator[subprocess.Popen]:
    """Start ``python -m module --connect endpoint ...`` and stop it (SIGTERM, then SIGKILL) after."""
    proc = subprocess.Popen([sys.executable, "-m", module, "--connect", endpoint, *args], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.fixture
def worlds_dir() -> Path:
    """The shared warehouse maps."""
    return WORLDS
