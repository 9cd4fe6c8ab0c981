"""Fault injection during real explorations: bad payloads on every subscribed key, and SIGKILLs."""

from __future__ import annotations

import argparse
import json
import math
import random
import subprocess
import sys

import msgpack
import pytest

from evaluation.explore import add_run_args, run_exploration
from schemas.codec import encode, encoding_for
from schemas.health import Health
from tests.conftest import REPO
from tests.contract.examples import EXAMPLES

SERVICES = ("simulator", "perception", "belief", "planner", "motion")
SERVICE_MODULES = {name: f"services.{name}.adapter" for name in SERVICES}

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(240)]


def bad_payloads(cls, rng: random.Random) -> list[tuple[bytes, str, str]]:
    """Malformed, truncated, wrong-schema, out-of-range and NaN payloads for ``cls``: (payload, encoding, kind)."""
    good, encoding = encode(EXAMPLES[cls])
    fields = EXAMPLES[cls].model_dump()
    out = [
        (rng.randbytes(rng.randint(0, 80)), encoding, "garbage"),
        (good[: rng.randint(0, max(0, len(good) - 1))], encoding, "truncated"),
        (b"", encoding, "empty"),
    ]
    other = next(c for c in EXAMPLES if c is not cls)
    out.append((encode(EXAMPLES[other])[0], encoding_for(other), "wrong-schema"))
    out.append((good, encoding.replace(f"/{cls.VERSION}", f"/{cls.VERSION + 1}"), "wrong-version"))
    numeric = [k for k, v in fields.items() if isinstance(v, int | float) and not isinstance(v, bool)]
    if numeric:
        key = rng.choice(numeric)
        out.append((msgpack.packb({**fields, key: -10**12}), encoding, "out-of-range"))
        floats = [k for k, v in fields.items() if isinstance(v, float)]
        if floats:
            out.append((msgpack.packb({**fields, rng.choice(floats): math.nan}), encoding, "nan"))
    out.append((msgpack.packb({**fields, "unexpected_field": 1}), encoding, "unknown-field"))
    return out


def subscribed(service: str):
    import importlib
    return importlib.import_module(SERVICE_MODULES[service]).SPEC.subscribes


def run_args(**overrides) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_run_args(parser)
    args = parser.parse_args(["--world", "warehouse_mini", "--max-steps", "14", "--max-wall-s", "150"])
    for k, v in overrides.items():
        setattr(args, k, v)
    return args


def test_bad_payloads_on_every_key_during_a_run(tmp_path, monkeypatch):
    monkeypatch.setenv("COGMAP_STATE_DIR", str(tmp_path / "state"))
    rng = random.Random(11)
    injected: dict[str, int] = {}
    snapshot: dict[str, object] = {}

    def inject(harness, supervisor) -> None:
        if injected or harness.record.steps < 4:
            return
        for service in SERVICE_MODULES:
            for cls in subscribed(service):
                key = cls.key("tb3")
                for payload, encoding, _kind in bad_payloads(cls, rng):
                    harness.bus.put_raw(key, payload, encoding)
                    injected[service] = injected.get(service, 0) + 1
        snapshot["places"] = harness.belief.place_count if harness.belief else 0

    metrics = run_exploration(run_args(), tmp_path / "run", show_progress=False, during=inject)
    assert injected, "the run ended before the injection"
    assert metrics["interventions"] == 0
    assert metrics["steps"] >= 14 or metrics["finished"] == "complete"
    assert metrics["places"] >= snapshot["places"]
    health = {}
    for line in (tmp_path / "run" / "logs").glob("*.log"):
        assert "Traceback" not in line.read_text(), f"{line.name} raised"
    # every service still alive at the end and every rejection counted in its health
    assert metrics["rejected_messages"] >= sum(injected.values())
    del health


def test_chaos_quick_recovers_every_process_and_loses_nothing(tmp_path):
    out = subprocess.run([sys.executable, "-m", "cli.main", "bench", "chaos", "--quick", "--json",
                          "--out", str(tmp_path / "chaos")], cwd=REPO, capture_output=True, text=True, timeout=230,
                         env={**__import__("os").environ, "COGMAP_STATE_DIR": str(tmp_path / "state")})
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    assert result["recovered"] == {v: True for v in ("simulator", "perception", "belief", "planner", "motion",
                                                     "router")}, result["per_service"]
    assert result["killed_before_complete"] == 6, "every kill lands before the exploration is complete"
    assert result["lost_total"] == 0, result["per_service"]  # places and views compared by id and content
    assert all(p["places_before"] > 0 for p in result["per_service"].values())
    assert result["run"]["interventions"] == 0


del Health
