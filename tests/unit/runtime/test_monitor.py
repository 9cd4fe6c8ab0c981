"""The monitor's table is a rich renderable: plain text off a terminal, no hand-written escape codes."""

from __future__ import annotations

import io

from rich.console import Console

from runtime.bus import ZenohBus
from runtime.monitor import Monitor, main_monitor
from schemas.codec import encode
from schemas.health import Health
from schemas.motion import Twist
from tests.contract.examples import EXAMPLES


def test_table_lists_keys_and_service_health_as_plain_text():
    monitor = Monitor()
    for tick in range(3):
        payload, encoding = encode(Twist(tick=tick, v_mps=0.1, w_radps=0.0))
        monitor.on_sample("cogmap/tb3/motion/cmd_vel/v1", payload, encoding)
    monitor.on_sample("cogmap/tb3/motion/cmd_vel/v1", b"junk", "application/msgpack;motion.Twist/1")
    payload, encoding = encode(EXAMPLES[Health])
    monitor.on_sample("cogmap/tb3/planner/health/v1", payload, encoding)
    out = io.StringIO()
    Console(file=out, width=200).print(monitor.table())
    text = out.getvalue()
    assert "\x1b" not in text
    assert "cogmap/tb3/motion/cmd_vel/v1" in text and "<undecodable" in text
    assert "services" in text and EXAMPLES[Health].service in text
    row = next(line for line in text.splitlines() if "cmd_vel" in line)
    assert " 4 " in row  # count


def test_table_without_health_has_only_keys():
    out = io.StringIO()
    Console(file=out, width=120).print(Monitor().table())
    assert "keys" in out.getvalue() and "services" not in out.getvalue()


def test_a_bad_key_expression_is_one_line_before_connecting(monkeypatch, capsys):
    def refuse(*args, **kwargs):
        raise AssertionError("connected")

    monkeypatch.setattr(ZenohBus, "open", refuse)
    assert main_monitor(["cogmap//tb3", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err == "cogmap monitor: invalid key expression 'cogmap//tb3': empty chunks are forbidden, as well as " \
                  "leading and trailing slashes\n", err
