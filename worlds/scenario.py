"""Scenarios: what happens to the world over simulated time, from a TOML file.

A scenario can set the world, start pose and seed, odometry drift (``[drift]``, the fields of
``OdometryConfig``), sensor faults (``[faults]``: a constant lidar dropout share, dropout intervals,
camera blackout intervals), obstacles that appear, move and disappear at given simulated times
(``[[obstacles]]``, optionally lidar-invisible), teleports (``[[teleports]]``, kidnapping, at a time
or at a coverage) and what the run must show (``[expect.kidnap]``, judged from the truth).
Example (the paper's moved box)::

    name = "moved box"
    world = "warehouse_mini"
    [[obstacles]]
    id = "box"
    size_m = [0.5, 0.5]
    pose = [0.9, 6.0, 0.0]
    [[obstacles.moves]]
    at_s = 60.0
    pose = [-0.6, 8.1, 0.3]

Times are simulated seconds since the start. ``load_scenario`` reads and validates a file; the
rest is pure.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from schemas.errors import describe_validation_error
from schemas.geometry import wrap_angle
from worlds.errors import ScenarioError
from worlds.maps import FloatArray

PoseTuple = tuple[float, float, float]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def box_polygon(x_m: float, y_m: float, yaw_rad: float, size_x_m: float, size_y_m: float) -> FloatArray:
    """Corners of a rectangle centred at ``(x, y)`` rotated by ``yaw``, shape (4, 2), metres, CCW."""
    hx, hy = size_x_m / 2.0, size_y_m / 2.0
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x_m, y_m])


class OdometryDrift(_Model):
    """Wheel odometry noise and drift of a scenario (the simulator's ``OdometryConfig`` fields)."""

    scale_error: float = Field(default=0.0, gt=-0.5, lt=0.5, description="Distance scale error (0.05 = +5 %).")
    yaw_bias_radps: float = 0.0
    yaw_bias_rad_per_m: float = 0.0
    v_noise_frac: float = Field(default=0.01, ge=0)
    w_noise_frac: float = Field(default=0.01, ge=0)


class ObstacleMove(_Model):
    """At ``at_s`` the obstacle jumps to ``pose`` ``[x_m, y_m, yaw_rad]`` (world frame)."""

    at_s: float = Field(ge=0)
    pose: PoseTuple


class ObstacleSpec(_Model):
    """A scenario obstacle: a box (``size_m``) or a convex polygon (``polygon``, in its own frame).

    It exists from ``appear_s`` until ``disappear_s`` (forever if absent).
    """

    id: str = Field(min_length=1, max_length=64)
    pose: PoseTuple
    size_m: tuple[float, float] | None = None
    polygon: list[tuple[float, float]] | None = None
    appear_s: float = Field(default=0.0, ge=0)
    disappear_s: float | None = None
    lidar_visible: bool = True
    camera_visible: bool = True
    colour_bgr: tuple[int, int, int] = (40, 110, 200)
    moves: list[ObstacleMove] = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> ObstacleSpec:
        if (self.size_m is None) == (self.polygon is None):
            raise ValueError(f"obstacle {self.id!r}: give exactly one of size_m or polygon")
        if self.size_m is not None and min(self.size_m) <= 0:
            raise ValueError(f"obstacle {self.id!r}: size_m must be positive, got {self.size_m}")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ValueError(f"obstacle {self.id!r}: a polygon needs at least 3 vertices")
        if self.disappear_s is not None and self.disappear_s <= self.appear_s:
            raise ValueError(f"obstacle {self.id!r}: disappear_s {self.disappear_s} must follow appear_s")
        times = [m.at_s for m in self.moves]
        if times != sorted(times):
            raise ValueError(f"obstacle {self.id!r}: moves must be in time order, got {times}")
        return self

    def pose_at(self, t_s: float) -> PoseTuple | None:
        """The obstacle's pose at time ``t_s``, or None when it does not exist then."""
        if t_s < self.appear_s or (self.disappear_s is not None and t_s >= self.disappear_s):
            return None
        pose = self.pose
        for move in self.moves:
            if move.at_s <= t_s:
                pose = move.pose
        return pose

    def polygon_at(self, pose: PoseTuple) -> FloatArray:
        """World-frame vertices at ``pose``, shape (n, 2), metres."""
        x, y, yaw = pose
        if self.size_m is not None:
            return box_polygon(x, y, yaw, self.size_m[0], self.size_m[1])
        local = np.asarray(self.polygon, dtype=np.float64)
        c, s = np.cos(yaw), np.sin(yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


class Interval(_Model):
    """A time interval ``[start_s, end_s)``."""

    start_s: float = Field(ge=0)
    end_s: float

    @model_validator(mode="after")
    def _check(self) -> Interval:
        if self.end_s <= self.start_s:
            raise ValueError(f"interval end_s {self.end_s} must follow start_s {self.start_s}")
        return self

    def contains(self, t_s: float) -> bool:
        """Whether ``t_s`` is inside."""
        return self.start_s <= t_s < self.end_s


class DropoutInterval(Interval):
    """An interval in which ``fraction`` of the lidar beams drop out."""

    fraction: float = Field(ge=0, le=1)


class Faults(_Model):
    """Sensor faults: a constant lidar dropout share, dropout intervals, camera blackouts."""

    lidar_dropout_fraction: float = Field(default=0.0, ge=0, le=1)
    lidar_dropout: list[DropoutInterval] = Field(default_factory=list)
    camera_blackout: list[Interval] = Field(default_factory=list)


class Teleport(_Model):
    """The robot is carried away (a kidnapping): when, and where to.

    When: at ``at_s`` simulated seconds, once the lidar coverage first reaches ``at_coverage`` (a
    fraction of the free area; in a hall the lidar sees half of from the start, a poor clock), or
    once the robot has driven ``at_distance_m``. Where: to ``pose`` (world frame), or, with ``to_start``, back to
    where the run started moved by ``offset`` (``[dx_m, dy_m, dyaw_rad]`` in the start's frame), a
    spot the robot has mapped in any world. Odometry follows only if ``move_odometry``.
    """

    at_s: float | None = Field(default=None, ge=0)
    at_coverage: float | None = Field(default=None, gt=0, lt=1)
    at_distance_m: float | None = Field(default=None, gt=0)
    pose: PoseTuple | None = None
    to_start: bool = False
    offset: PoseTuple = (0.0, 0.0, 0.0)
    move_odometry: bool = False

    @model_validator(mode="after")
    def _check(self) -> Teleport:
        if sum(t is not None for t in (self.at_s, self.at_coverage, self.at_distance_m)) != 1:
            raise ValueError("a teleport needs exactly one of at_s, at_coverage or at_distance_m")
        if (self.pose is None) == (not self.to_start):
            raise ValueError("a teleport needs exactly one of pose or to_start = true")
        return self

    def target(self, start: PoseTuple) -> PoseTuple:
        """Where the robot goes (world frame), given the run's true start pose."""
        if self.pose is not None:
            return self.pose
        sx, sy, syaw = start
        dx, dy, dyaw = self.offset
        c, s = math.cos(syaw), math.sin(syaw)
        return sx + c * dx - s * dy, sy + s * dx + c * dy, wrap_angle(syaw + dyaw)


class KidnapExpectation(_Model):
    """What a kidnapped scenario asserts, judged from the truth after every teleport (``evaluation.kidnap``).

    The belief stops claiming to be localised within ``detected_within_steps`` observations,
    is localised within ``relocalised_error_m`` of the truth within ``relocalised_within_steps``,
    and, over the whole run, never claims to be localised while its pose is more than
    ``localised_error_bound_m`` from the truth.
    """

    detected_within_steps: int = Field(default=3, ge=1)
    relocalised_within_steps: int = Field(default=10, ge=1)
    relocalised_error_m: float = Field(default=0.5, gt=0)
    localised_error_bound_m: float = Field(default=1.0, gt=0)


class Expectations(_Model):
    """What a scenario asserts about the run (checked in the report, ``metrics.json`` ``expectations``)."""

    kidnap: KidnapExpectation | None = None


class Scenario(_Model):
    """A whole scenario file (see the module docstring)."""

    name: str = ""
    description: str = ""
    world: str | None = None
    start: PoseTuple | None = None
    seed: int | None = Field(default=None, ge=0)
    drift: OdometryDrift | None = None
    faults: Faults = Faults()
    obstacles: list[ObstacleSpec] = Field(default_factory=list)
    teleports: list[Teleport] = Field(default_factory=list)
    expect: Expectations = Expectations()

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        ids = [o.id for o in self.obstacles]
        if len(ids) != len(set(ids)):
            raise ValueError(f"obstacle ids must be unique, got {ids}")
        return self

    def obstacles_at(self, t_s: float) -> dict[str, PoseTuple]:
        """Pose of every obstacle that exists at ``t_s``, by id."""
        out: dict[str, PoseTuple] = {}
        for obstacle in self.obstacles:
            pose = obstacle.pose_at(t_s)
            if pose is not None:
                out[obstacle.id] = pose
        return out

    def dropout_at(self, t_s: float, default: float) -> float:
        """Lidar dropout share at ``t_s``: the largest active one (``default`` is the configured one)."""
        fraction = max(default, self.faults.lidar_dropout_fraction)
        for interval in self.faults.lidar_dropout:
            if interval.contains(t_s):
                fraction = max(fraction, interval.fraction)
        return fraction

    def blackout_at(self, t_s: float) -> bool:
        """Whether the cameras are blacked out at ``t_s``."""
        return any(interval.contains(t_s) for interval in self.faults.camera_blackout)

    def teleports_in(self, t0_s: float, t1_s: float) -> list[Teleport]:
        """Timed teleports with ``t0_s < at_s <= t1_s``, in time order."""
        timed = [t for t in self.teleports if t.at_s is not None and t0_s < t.at_s <= t1_s]
        return sorted(timed, key=lambda t: t.at_s or 0.0)

    def progress_teleports(self, coverage: float, distance_m: float, fired: frozenset[int]) -> list[int]:
        """Indices of the coverage- or distance-triggered teleports due that have not ``fired`` yet."""
        return [k for k, t in enumerate(self.teleports) if k not in fired and (
            (t.at_coverage is not None and coverage >= t.at_coverage)
            or (t.at_distance_m is not None and distance_m >= t.at_distance_m))]


def parse_scenario(text: str, *, source: str = "<scenario>") -> Scenario:
    """Validate scenario TOML text.

    Raises:
        ScenarioError: bad TOML, or fields that do not validate (the message lists each bad key).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from exc
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(f"{source}: invalid scenario: {describe_validation_error(exc)}") from exc


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises:
        ScenarioError: the file cannot be read or does not validate.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {path}: {exc}") from exc
    return parse_scenario(text, source=str(path))
