"""A full disk and a read-only folder: one line at the CLI, the run stops, nothing half written is left.

Real ENOSPC and EROFS, in a private mount namespace (``unshare -rm``: a user namespace mapping this user
to root, so no privilege is needed on the host) with a small tmpfs as the run folder.

Before (issue 17, finding 4): with ``--out`` on a full disk the belief saved nothing and said so only in
its log, the CLI died with an ``OSError`` traceback and left 0-byte ``.tmp`` files; ``--resume`` from a
read-only folder gave a traceback.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration]


def in_namespace(script: str, tmp_path, timeout: float) -> subprocess.CompletedProcess[str]:
    if shutil.which("unshare") is None:
        pytest.fail("unshare (util-linux) is needed for the disk tests")
    env = {**os.environ, "COGMAP_STATE_DIR": str(tmp_path / "state"), "PYTHONUNBUFFERED": "1"}
    return subprocess.run(["unshare", "-rm", "sh", "-c", script], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.timeout(300)
def test_a_full_disk_stops_the_run_with_one_line_and_no_temporary_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    script = (f"mount -t tmpfs -o size=160k tmpfs {out} && "
              f"{sys.executable} -m cli.main explore --world warehouse_mini --quiet --max-steps 60 "
              f"--max-wall-s 200 --out {out}; code=$?; "
              f"echo TMP-FILES: $(find {out} -name '*.tmp' | wc -l) >&2; exit $code")
    proc = in_namespace(script, tmp_path, timeout=280)
    lines = [line for line in proc.stderr.splitlines() if not line.startswith(("TMP-FILES", "20"))]
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert re.fullmatch(r"cogmap explore: error: .*No space left on device \(ENOSPC\)", lines[-1]), proc.stderr[-3000:]
    assert "TMP-FILES: 0" in proc.stderr


@pytest.mark.timeout(120)
@pytest.mark.parametrize("flag", ["--resume", "--out"])
def test_a_read_only_folder_is_one_line(tmp_path, flag):
    out = tmp_path / "ro"
    out.mkdir()
    script = (f"mount -t tmpfs -o size=1m tmpfs {out} && mkdir -p {out}/state/belief && "
              f"mount -o remount,ro {out} && "
              f"exec {sys.executable} -m cli.main explore --world warehouse_mini --quiet {flag} {out}")
    proc = in_namespace(script, tmp_path, timeout=100)
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert lines == [f"cogmap explore: error: {flag} {out}: cannot write there: Read-only file system (EROFS)"]
