"""No test asserts how fast something was: speed belongs in ``cogmap bench`` (``benchmarks/``).

A test may wait with a timeout (``assert wait_for(..., timeout=20)``, ``assert time.monotonic() <
deadline``: that is how it fails instead of hanging), but an assertion that compares a measured wall
time with a limit (``assert time.monotonic() - t0 < 3.0``, ``assert elapsed < 5``) fails on a busy
machine and passes on a broken one that happens to be quick.
"""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
_CLOCKS = {"monotonic", "perf_counter", "time", "monotonic_ns", "perf_counter_ns", "time_ns"}
_TIMED_NAMES = ("elapsed", "wall_s", "took")


def _is_clock_call(node: ast.AST) -> bool:
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in _CLOCKS
            and isinstance(node.func.value, ast.Name) and node.func.value.id == "time")


def _is_measured_time(node: ast.AST) -> bool:
    """``time.monotonic() - t0`` (a difference with a clock reading) or a name like ``elapsed``."""
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub):
        return any(_is_clock_call(n) for n in ast.walk(node))
    return isinstance(node, ast.Name) and node.id.lower().startswith(_TIMED_NAMES)


def wall_clock_assertions(source: str) -> list[int]:
    """Lines of ``source`` whose ``assert`` compares a measured wall time with a bound."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Assert):
            for cmp in (n for n in ast.walk(node.test) if isinstance(n, ast.Compare)):
                if any(_is_measured_time(side) for side in [cmp.left, *cmp.comparators]):
                    lines.append(node.lineno)
    return lines


def test_no_test_asserts_a_wall_clock_duration():
    found = {str(p.relative_to(TESTS)): lines for p in sorted(TESTS.rglob("*.py"))
             if (lines := wall_clock_assertions(p.read_text()))}
    assert found == {}


def test_the_check_tells_a_timed_assertion_from_a_timeout():
    timed = "import time\nt0 = time.monotonic()\nassert time.monotonic() - t0 < 3.0\nelapsed = 1\nassert elapsed < 5\n"
    waits = ("import time\ndeadline = time.monotonic() + 5\nassert time.monotonic() < deadline, 'stuck'\n"
             "assert wait_for(lambda: True, timeout=20)\nassert up.wait(20) == 0\n")
    assert wall_clock_assertions(timed) == [3, 5]
    assert wall_clock_assertions(waits) == []
