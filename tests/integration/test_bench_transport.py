import json
import subprocess
import sys

import pytest

from tests.conftest import REPO


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_bench_transport_prints_its_json():
    out = subprocess.run([sys.executable, "-m", "cli.main", "bench", "transport", "--quick", "--json"],
                         cwd=REPO, capture_output=True, text=True, timeout=50)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in ("rtt_small_p50_ms", "rtt_small_p99_ms", "rtt_large_p50_ms", "throughput_msgs_per_s"):
        assert result[key] > 0
    assert result["throughput_lost"] == 0
    assert 150 <= result["small_payload_b"] <= 500  # a TruthState (rev 3: 408 B)
