"""Base of every wire message, and the small shared nouns (poses, arrays, images).

Pure data: imports pydantic and the standard library only. Nothing here touches the network.

Conventions (REP-103): metres, radians, x forward, yaw counter-clockwise. Units and frames live in
field names: ``odom_x_m`` is in the wheel-odometry frame, ``believed_x_m`` in the belief's own frame,
``true_x_m`` in the simulator's world frame (evaluation only).
"""

from __future__ import annotations

import array
import math
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.limits import Metres, Radians

REGISTRY: dict[str, type[Message]] = {}
"""Schema name (``"sim.LaserScan"``) to message class, filled as classes are defined."""

DTYPE_ITEMSIZE: dict[str, int] = {"float32": 4, "float64": 8, "uint8": 1, "int32": 4, "uint16": 2}
_ARRAY_CODE = {"float32": "f", "float64": "d", "uint8": "B", "int32": "i", "uint16": "H"}


class Frozen(BaseModel):
    """A closed, immutable, finite record: unknown fields, NaN and infinity are rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=False)


class Message(Frozen):
    """Base of every wire message.

    Subclasses set ``SERVICE`` (the producing service), ``TOPIC`` and ``VERSION`` (major version,
    part of the key and of the encoding). ``SCHEMA`` is derived as ``"<service>.<ClassName>"``.
    A breaking change (rename, retype, new units) bumps ``VERSION``; an optional field with a
    default does not, and goes into the class docstring's change log.
    """

    SERVICE: ClassVar[str] = ""
    TOPIC: ClassVar[str] = ""
    VERSION: ClassVar[int] = 1
    SCHEMA: ClassVar[str] = ""

    stamp_ns: int = Field(default=0, ge=0, lt=2**63, description="Simulated or sensor time, nanoseconds.")

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("TOPIC"):
            cls.SCHEMA = f"{cls.SERVICE}.{cls.__name__}"
            if cls.SCHEMA in REGISTRY and REGISTRY[cls.SCHEMA] is not cls:
                raise TypeError(f"schema {cls.SCHEMA!r} defined twice")
            REGISTRY[cls.SCHEMA] = cls

    @classmethod
    def key(cls, robot_id: str, *, service: str | None = None) -> str:
        """The zenoh key expression of this message for ``robot_id`` (see ``schemas.keys``)."""
        from schemas.keys import key_for

        return key_for(cls, robot_id, service=service)


class Pose2D(Frozen):
    """A planar pose: position in metres, heading in radians (frame given by the owning field)."""

    x_m: Metres
    y_m: Metres
    yaw_rad: Radians = 0.0


class Point2D(Frozen):
    """A planar point in metres."""

    x_m: Metres
    y_m: Metres


class ArrayData(Frozen):
    """A numeric array on the wire: raw little-endian bytes, a dtype name and a shape.

    Every element must be finite; the length of ``data`` must match ``shape`` and ``dtype``.
    Services convert with ``numpy.frombuffer(a.data, a.dtype).reshape(a.shape)``.
    """

    dtype: Literal["float32", "float64", "uint8", "int32", "uint16"]
    shape: tuple[int, ...] = Field(max_length=8)
    data: bytes

    @model_validator(mode="after")
    def _check(self) -> ArrayData:
        count = math.prod(self.shape)
        if any(n < 0 for n in self.shape):
            raise ValueError(f"negative dimension in shape {self.shape}")
        expected = count * DTYPE_ITEMSIZE[self.dtype]
        if len(self.data) != expected:
            raise ValueError(
                f"array data has {len(self.data)} bytes, expected {expected} for shape {self.shape} "
                f"and dtype {self.dtype}"
            )
        if self.dtype.startswith("float") and count:
            values = array.array(_ARRAY_CODE[self.dtype])
            values.frombytes(self.data)
            if not all(math.isfinite(v) for v in values):
                raise ValueError("array contains NaN or infinity")
        return self


class Image(Frozen):
    """An 8-bit image, row-major, ``bgr8`` (3 channels) or ``mono8`` (1 channel)."""

    width_px: int = Field(gt=0, le=8192)
    height_px: int = Field(gt=0, le=8192)
    encoding: Literal["bgr8", "mono8"] = "bgr8"
    data: bytes

    @model_validator(mode="after")
    def _check(self) -> Image:
        channels = 3 if self.encoding == "bgr8" else 1
        expected = self.width_px * self.height_px * channels
        if len(self.data) != expected:
            raise ValueError(
                f"image data has {len(self.data)} bytes, expected {expected} "
                f"({self.width_px}x{self.height_px} {self.encoding})"
            )
        return self
