"""The live view in a real headless browser: Debian's chromium, driven by playwright, during a real run.

``cogmap explore --view-port 0`` serves the view beside a short exploration; a second, standalone
``cogmap view`` joins the same run once it has places (it finds the composition the way ``cogmap ps``
does, and must get the map it missed by a snapshot). Both pages are loaded in chromium and read
through the state object the page exposes (``window.cogmapView``): places appear, the true pose moves,
decisions arrive with their terms, and the canvas is drawn.

Needs ``pip install playwright`` (the dev extra) and ``apt-get install chromium``; playwright never
downloads a browser here (``executable_path``; ``COGMAP_CHROMIUM`` names another chromium). Set
``COGMAP_VIEW_SCREENSHOT=PATH`` to save a screenshot of the page during the run.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(240)]

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
URL = re.compile(r"cogmap view: (http://127\.0\.0\.1:\d+/)")


def chromium_path() -> str:
    """Debian's chromium, or a failure that says how to get it (this test is not skipped)."""
    path = os.environ.get("COGMAP_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(path).exists():
        pytest.fail(f"chromium is missing ({path}): install Debian's with 'apt-get install -y chromium' (as root; "
                    ".ci/run does it), or point COGMAP_CHROMIUM at one. Playwright must not download a browser.",
                    pytrace=False)
    return path


def sync_playwright():
    try:
        from playwright.sync_api import sync_playwright as start
    except ImportError:
        pytest.fail("playwright is missing: 'pip install playwright' (it is in the dev extra: "
                    "pip install -e '.[dev]'); the browser is Debian's chromium (apt-get install chromium).",
                    pytrace=False)
    return start()


class Process:
    """A cogmap command with its stderr read in the background; it is stopped (SIGTERM, then SIGKILL) by stop()."""

    def __init__(self, args: list[str], env: dict[str, str]):
        self.proc = subprocess.Popen([sys.executable, "-m", "cli.main", *args], cwd=REPO, env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.url: str | None = None
        self._got_url = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)
            if self.url is None and (m := URL.search(line)):
                self.url = m.group(1)
                self._got_url.set()

    def wait_url(self, timeout_s: float) -> str:
        if not self._got_url.wait(timeout_s):
            self.stop()
            pytest.fail(f"no view address after {timeout_s} s; stderr:\n{''.join(self.lines)[-3000:]}")
        assert self.url is not None
        return self.url

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(40)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._reader.join(5)
        return self.proc.returncode

    @property
    def stderr(self) -> str:
        return "".join(self.lines)


def view_state(page) -> dict:
    return page.evaluate("""() => {
        const v = window.cogmapView;
        return {connected: v.connected, places: v.places.length, visited: v.places.filter((p) => p[3]).length,
                edges: v.edges.length, truth: v.truth, belief: v.belief, decisions: v.decisions,
                firstMapPlaces: v.firstMapPlaces, world: v.world && v.world.name, received: v.received,
                trueTrail: v.trueTrail.length};
    }""")


def drawn_fraction(page) -> float:
    """Share of canvas pixels that differ from the background colour."""
    return page.evaluate("""() => {
        const c = document.getElementById('canvas'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i] !== 0xec || d[i + 1] !== 0xef || d[i + 2] !== 0xf1) n++;
        return n / (d.length / 4);
    }""")


def wait_until(page, js: str, arg, timeout_s: float, what: str, proc: Process) -> None:
    try:
        page.wait_for_function(js, arg=arg, timeout=timeout_s * 1000, polling=200)
    except Exception as exc:  # playwright's TimeoutError
        pytest.fail(f"{what} within {timeout_s} s: {exc}\npage: {view_state(page)}\nrun stderr:\n{proc.stderr[-3000:]}")


def test_the_live_view_shows_the_run_in_a_real_browser(tmp_path):
    browser_path = chromium_path()
    playwright = sync_playwright()
    env = {**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state")}
    run = Process(["explore", "--world", "warehouse_large", "--max-steps", "400", "--max-wall-s", "150",
                   "--out", str(tmp_path / "run"), "--quiet", "--view-port", "0"], env)
    joiner: Process | None = None
    try:
        url = run.wait_url(60)
        with playwright as pw:
            browser = pw.chromium.launch(executable_path=browser_path, headless=True, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 720})
                errors: list[str] = []
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                page.goto(url)

                # places appear, the robot moves
                wait_until(page, "() => window.cogmapView.places.length > 5 && window.cogmapView.truth", None, 60,
                           "no places and pose on the page", run)
                first = view_state(page)
                assert first["connected"] and first["world"] == "warehouse_large"
                wait_until(page, """([x, y, tick]) => {
                    const t = window.cogmapView.truth;
                    return t.tick > tick && Math.hypot(t.pose[0] - x, t.pose[1] - y) > 0.5;
                }""", [*first["truth"]["pose"][:2], first["truth"]["tick"]], 60, "the robot did not move", run)
                wait_until(page, "() => window.cogmapView.decisions.length >= 2 && window.cogmapView.belief", None,
                           30, "no decisions", run)
                later = view_state(page)
                assert later["places"] >= first["places"] and later["visited"] >= 1 and later["edges"] > 0
                assert later["trueTrail"] > first["trueTrail"] >= 1
                assert later["truth"]["coverage"] > 0 and later["truth"]["start"] is not None
                last = later["decisions"][-1]
                assert last["mode"] in ("explore", "relocalise", "goal", "frontier", "idle")
                assert {"info_gain", "utility", "collision_cost", "value"} <= set(last["candidates"][0])
                # the believed pose, placed by start ∘ believed, lies near the true one
                sx, sy, syaw = later["truth"]["start"]
                bx, by = later["belief"]["pose"][:2]
                wx, wy = sx + math.cos(syaw) * bx - math.sin(syaw) * by, sy + math.sin(syaw) * bx + math.cos(syaw) * by
                assert math.hypot(wx - later["truth"]["pose"][0], wy - later["truth"]["pose"][1]) < 3.0
                assert drawn_fraction(page) > 0.2, "the canvas is (nearly) empty"
                if shot := os.environ.get("COGMAP_VIEW_SCREENSHOT"):
                    page.screenshot(path=shot)

                # a standalone view joins mid-run: it finds the composition and gets the map it missed
                known = later["places"]
                joiner = Process(["view", "--port", "0", "--world", "warehouse_large"], env)
                page2 = browser.new_page(viewport={"width": 1000, "height": 700})
                page2.on("pageerror", lambda exc: errors.append(str(exc)))
                page2.goto(joiner.wait_url(30))
                wait_until(page2, "() => window.cogmapView.firstMapPlaces !== undefined && window.cogmapView.truth",
                           None, 30, "the joining view got no map", joiner)
                joined = view_state(page2)
                assert joined["firstMapPlaces"] >= known, "the joining view did not get the whole map at once"
                assert joined["world"] == "warehouse_large"
                assert not errors, errors
            finally:
                browser.close()
    finally:
        joined_code = joiner.stop() if joiner is not None else 0
        run_code = run.stop()
    assert joined_code == 0, joiner.stderr[-2000:] if joiner else ""
    assert "Traceback" not in (joiner.stderr if joiner else "") and "Traceback" not in run.stderr, run.stderr[-3000:]
    assert run_code in (0, 130), run.stderr[-3000:]  # 130: stopped by the test (SIGTERM) before it finished
