"""The README's remote-module recipe works as written, from a second network namespace.

Before (issue 17, finding 6): the TLS endpoint was bound to 127.0.0.1 and the certificate named only
localhost, so a module on another machine could not join as the README said. Now ``cogmap up
--tls-host HOST --listen tls/ADDR:PORT`` makes a certificate naming HOST and an endpoint it can reach.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(400)]


def test_a_remote_planner_in_another_network_namespace_takes_over(tmp_path):
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.fail("unshare and ip (util-linux, iproute2) are needed for this test")
    proc = subprocess.run(["unshare", "-rn", sys.executable, "-m", "tests.integration.remote_netns",
                           str(tmp_path / "state")], cwd=REPO, capture_output=True, text=True, timeout=380)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result == {"remote_alive": True, "remote_decided": True}
