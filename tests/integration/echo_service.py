"""A minimal service for runtime tests: answers each Twist with an Odometry of the next tick.

Run as ``python -m tests.integration.echo_service --connect ENDPOINT``.
"""

from __future__ import annotations

from collections.abc import Iterable

from pydantic import BaseModel, ConfigDict

from runtime.service import ServiceSpec
from runtime.settings import service_main
from schemas.base import Message
from schemas.motion import Twist
from schemas.simulator import Odometry

SPEC = ServiceSpec(name="echo", subscribes=(Twist,), publishes=(Odometry,))


class EchoConfig(BaseModel):
    """Nothing to configure but a gain, to exercise --set."""

    model_config = ConfigDict(extra="forbid")
    gain: float = 1.0


class Echo:
    """Twist(tick k) -> Odometry(tick k+1) with x = gain * v."""

    def __init__(self, config: EchoConfig):
        self.config = config

    def handle(self, msg: Message) -> Iterable[Message]:
        assert isinstance(msg, Twist)
        return [Odometry(tick=msg.tick + 1, odom_x_m=self.config.gain * msg.v_mps, odom_y_m=0.0, odom_yaw_rad=0.0,
                         v_mps=msg.v_mps, w_radps=msg.w_radps)]


if __name__ == "__main__":
    raise SystemExit(service_main("echo", EchoConfig, lambda cfg, bus: (SPEC, Echo(cfg))))
