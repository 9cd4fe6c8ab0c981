"""A minimal service for runtime tests: answers each Twist with an Odometry of the next tick.

Run as ``python -m tests.integration.echo_service --connect ENDPOINT``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from pydantic import BaseModel, ConfigDict

from runtime.service import ServiceSpec
from runtime.settings import service_main
from schemas.base import Message
from schemas.errors import ServiceFailure
from schemas.motion import Twist
from schemas.simulator import Odometry

SPEC = ServiceSpec(name="echo", subscribes=(Twist,), publishes=(Odometry,))


class EchoConfig(BaseModel):
    """A gain, to exercise --set; a tick to hang on (the watchdog) and one to fail on (a fatal error)."""

    model_config = ConfigDict(extra="forbid")
    gain: float = 1.0
    hang_on_tick: int = -1
    fail_on_tick: int = -1


class Echo:
    """Twist(tick k) -> Odometry(tick k+1) with x = gain * v."""

    def __init__(self, config: EchoConfig):
        self.config = config

    def handle(self, msg: Message) -> Iterable[Message]:
        assert isinstance(msg, Twist)
        if msg.tick == self.config.hang_on_tick:
            while True:  # a handler that never returns (and ignores SIGTERM's flag)
                time.sleep(1.0)
        if msg.tick == self.config.fail_on_tick:
            raise ServiceFailure("cannot save to /nowhere: No space left on device (ENOSPC)")
        return [Odometry(tick=msg.tick + 1, odom_x_m=self.config.gain * msg.v_mps, odom_y_m=0.0, odom_yaw_rad=0.0,
                         v_mps=msg.v_mps, w_radps=msg.w_radps)]


if __name__ == "__main__":
    raise SystemExit(service_main("echo", EchoConfig, lambda cfg, bus: (SPEC, Echo(cfg))))
