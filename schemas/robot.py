"""The robot's body and action model: one definition that every service's configuration embeds.

A composition can set it once for all services (``[robot]`` in a compose file); each service's
configuration carries it as ``body``. Pure data (pydantic), no behaviour.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field, field_validator

from schemas.base import Frozen
from schemas.rig import DEFAULT_RIG, RIGS, SensorRig, resolve_rig


class RobotBody(Frozen):
    """Size of the robot, the length and count of its moves, and its sensor rig.

    Defaults: the paper's TurtleBot3 Waffle (base 0.265 x 0.265 m, modelled as a 0.22 m disc),
    12 yaw sectors of 30 degrees and moves of 0.65 m (de Tinguy et al., ICCAS 2025), with the
    ``tb3`` rig (``schemas.rig``).

    Attributes:
        radius_m: Radius of the disc the body is modelled as, metres.
        step_m: Length of one action in free space, metres.
        sector_count: Yaw sectors of the action model (actions ``0..n-1``, STAY is ``n``).
        rig: The lidar and cameras: a shipped rig's name, or a table naming one with overrides
            (``schemas.rig.resolve_rig``).
    """

    radius_m: float = Field(default=0.22, gt=0.01, le=2.0)
    step_m: float = Field(default=0.65, gt=0.05, le=10.0)
    sector_count: int = Field(default=12, ge=3, le=63)
    rig: SensorRig = Field(default_factory=lambda: RIGS[DEFAULT_RIG])

    @field_validator("rig", mode="before")
    @classmethod
    def _named_rig(cls, data: Any) -> Any:
        return resolve_rig(data)

    @property
    def action_count(self) -> int:
        """Number of actions: the sectors plus STAY."""
        return self.sector_count + 1

    @property
    def stay_action(self) -> int:
        """Index of STAY."""
        return self.sector_count


def share_body(data: Any, *sections: str) -> Any:
    """A service configuration's raw input with its ``body`` copied into the named sub-sections.

    For a ``model_validator(mode="before")``: a service has one ``body``; sub-configurations that
    pure functions receive on their own (a controller's, a planning strategy's) carry a copy, so a
    composition's ``[robot]`` reaches them too. Input without a ``body`` is returned unchanged.
    """
    if not isinstance(data, dict) or "body" not in data:
        return data
    body = data["body"]
    out = dict(data)
    for name in sections:
        section = out.get(name, {})
        if isinstance(section, BaseModel):
            out[name] = section.model_copy(update={"body": RobotBody.model_validate(body)})
        else:
            out[name] = {**dict(section), "body": body}
    return out
