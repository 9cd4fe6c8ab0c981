"""Importing any module of the packages does nothing: no output, no exit, no file, no thread.

``pytest --doctest-modules`` imports every module of the packages (``pyproject.toml``), so a module that
runs at import (``raise SystemExit(main())`` in a ``__main__.py`` without its guard) would end or
pollute the test run. The import runs in a fresh interpreter in an empty folder; the last test shows
the check catching an unguarded ``__main__.py`` and a module that writes a file.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("schemas", "runtime", "worlds", "services", "evaluation", "benchmarks", "cli")

_IMPORT_ALL = r"""
import importlib, json, pkgutil, sys, threading
names = []
for package in sys.argv[1:]:
    names.append(package)
    for info in pkgutil.walk_packages(importlib.import_module(package).__path__, package + "."):
        importlib.import_module(info.name)
        names.append(info.name)
sys.stdout.write("\nIMPORTED " + json.dumps({"modules": names, "threads": threading.active_count()}))
"""


def import_all(packages: tuple[str, ...], *, path: Path, cwd: Path) -> list[str]:
    """Import every module of ``packages`` (found on ``path``) in a fresh interpreter run in ``cwd``.

    Returns:
        What went wrong (empty when every import was silent and left nothing behind).
    """
    env = {**os.environ, "PYTHONPATH": str(path), "PYTHONDONTWRITEBYTECODE": "1"}
    proc = subprocess.run([sys.executable, "-c", _IMPORT_ALL, *packages], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=100)
    problems = []
    head, marker, tail = proc.stdout.rpartition("\nIMPORTED ")
    if not marker:
        head = proc.stdout
    if proc.returncode != 0 or not marker:
        problems.append(f"the imports ended early (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
    if head or proc.stderr:
        problems.append(f"output at import: {(head + proc.stderr).strip()[:500]!r}")
    if marker:
        report = json.loads(tail)
        if report["threads"] != 1:
            problems.append(f"{report['threads'] - 1} thread(s) started at import")
    left = sorted(p.name for p in cwd.iterdir())
    if left:
        problems.append(f"files written at import: {left}")
    return problems


def test_importing_every_module_has_no_side_effect(tmp_path: Path) -> None:
    assert import_all(PACKAGES, path=REPO, cwd=tmp_path) == []


def test_the_check_catches_an_unguarded_main_and_a_module_that_writes(tmp_path: Path) -> None:
    src, run = tmp_path / "src", tmp_path / "run"
    (src / "probe_pkg").mkdir(parents=True)
    run.mkdir()
    (src / "probe_pkg" / "__init__.py").write_text("")
    (src / "probe_pkg" / "ok.py").write_text("def main():\n    print('hello')\n    return 0\n")
    guarded = "from probe_pkg.ok import main\n\nif __name__ == '__main__':\n    raise SystemExit(main())\n"
    (src / "probe_pkg" / "__main__.py").write_text(guarded)
    assert import_all(("probe_pkg",), path=src, cwd=run) == []

    (src / "probe_pkg" / "__main__.py").write_text("from probe_pkg.ok import main\n\nraise SystemExit(main())\n")
    problems = import_all(("probe_pkg",), path=src, cwd=run)
    assert any("ended early" in p for p in problems) and any("hello" in p for p in problems)

    (src / "probe_pkg" / "__main__.py").write_text(guarded)
    (src / "probe_pkg" / "writes.py").write_text("open('state.json', 'w').close()\n")
    assert import_all(("probe_pkg",), path=src, cwd=run) == ["files written at import: ['state.json']"]
