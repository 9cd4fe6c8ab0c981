"""Benchmark suites: which worlds, starts, planners and limits a ``cogmap bench explore --suite`` runs.

A suite is a TOML file in ``benchmarks/suites/`` (or any path)::

    description = "every shipped world and generated offices, houses and warehouses"
    planners = ["aif", "frontier", "oracle"]
    starts = 1                    # the first N start poses of each world
    seed = 0

    [limits]                      # of every run; a world's own [worlds.limits] win
    max_distance_m = 400.0

    [[worlds]]
    name = "warehouse_mini"       # a shipped world (worlds.maps.WORLD_NAMES)

    [[worlds]]
    name = "aws_small_warehouse_slam"
    poses = [[1.38, -5.43, 1.48]] # start poses of a world without (or instead of) its starts.toml

    [[worlds]]
    generate = { kind = "office", area_m2 = 60, seed = 1 }   # worlds.generate, made on demand
    limits = { max_distance_m = 150.0 }

Generated worlds are written into ``CACHE/worlds/<name>/`` as ``cogmap world generate`` would
write them; the generator is deterministic, so a world is generated again in memory at every
suite run and its files are rewritten only if their bytes changed (a changed generator cannot
leave a stale world behind). The coverage ceiling of every world and start is computed once into
``CACHE/ceilings/`` before the runs (``services.simulator.checkpoint.ensure_ceiling``), so that
every run reports it from its first tick.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from runtime.files import write_atomic
from schemas.errors import ConfigError, describe_validation_error
from worlds.errors import GenerationError, WorldError
from worlds.generate import generate_world, world_name
from worlds.maps import WORLD_NAMES, Pose, default_start, load_world
from worlds.save import world_files

SUITES_DIR = Path(__file__).parent / "suites"
PLANNERS = ("aif", "frontier", "oracle")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RunLimits(_Model):
    """Limits of one run (None: the harness's default, or the suite's)."""

    max_distance_m: float | None = Field(default=None, gt=0)
    max_steps: int | None = Field(default=None, gt=0)
    max_wall_s: float | None = Field(default=None, gt=0)

    def over(self, base: RunLimits) -> RunLimits:
        """These limits where set, else ``base``'s."""
        return RunLimits(**{k: v if v is not None else getattr(base, k) for k, v in self.model_dump().items()})


class Generated(_Model):
    """Arguments of ``worlds.generate.generate_world``."""

    kind: Literal["office", "house", "warehouse"]
    area_m2: float = Field(ge=20, le=2000)
    seed: int = Field(default=0, ge=0)


class SuiteWorld(_Model):
    """One world of a suite: shipped (``name``) or generated (``generate``)."""

    name: str | None = None
    generate: Generated | None = None
    starts: int | None = Field(default=None, ge=1, le=5, description="Overrides the suite's starts.")
    poses: list[tuple[float, float, float]] | None = Field(default=None, min_length=1)
    limits: RunLimits = Field(default_factory=RunLimits)

    @model_validator(mode="after")
    def _one_source(self) -> SuiteWorld:
        if (self.name is None) == (self.generate is None):
            raise ValueError("give a world either a name (a shipped world) or generate = {kind, area_m2, seed}")
        if self.name is not None and self.name not in WORLD_NAMES:
            raise ValueError(f"no shipped world {self.name!r} (have {', '.join(WORLD_NAMES)})")
        return self

    @property
    def label(self) -> str:
        """The world's name in reports: the shipped name or ``KIND_AREA_sSEED``."""
        if self.generate is not None:
            return world_name(self.generate.kind, self.generate.area_m2, self.generate.seed)
        assert self.name is not None
        return self.name


class Suite(_Model):
    """A whole suite file."""

    description: str = ""
    planners: list[Literal["aif", "frontier", "oracle"]] = Field(default_factory=lambda: list(PLANNERS),
                                                                  min_length=1)
    starts: int = Field(default=1, ge=1, le=5)
    seed: int = Field(default=0, ge=0)
    limits: RunLimits = Field(default_factory=RunLimits)
    worlds: list[SuiteWorld] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique(self) -> Suite:
        labels = [w.label for w in self.worlds]
        twice = sorted({x for x in labels if labels.count(x) > 1})
        if twice:
            raise ValueError(f"worlds listed twice: {', '.join(twice)}")
        return self


def suite_names() -> list[str]:
    """The suites shipped in ``benchmarks/suites/``."""
    return sorted(p.stem for p in SUITES_DIR.glob("*.toml"))


def parse_suite(text: str, *, source: str = "suite") -> Suite:
    """A suite from TOML text.

    Raises:
        ConfigError: not TOML, or not a valid suite (one line naming the bad keys).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    try:
        return Suite.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {describe_validation_error(exc)}") from exc


def load_suite(name_or_path: str) -> Suite:
    """A shipped suite by name (``dev``) or a suite file by path.

    Raises:
        ConfigError: no such suite, or an invalid one.
    """
    path = Path(name_or_path)
    if not path.is_file():
        path = SUITES_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ConfigError(f"no suite {name_or_path!r}: a file, or one of {', '.join(suite_names()) or 'none'}")
    return parse_suite(path.read_text(), source=str(path))


@dataclass(frozen=True)
class WorldRun:
    """A suite world made ready to run: where its map is and which starts it is run from.

    Attributes:
        label: Its name in reports.
        world: What ``--world`` or ``--map`` takes: a shipped name, or the generated world's folder.
        generated: Whether ``world`` is a folder of a generated world.
        poses: Start poses, world frame.
        limits: The run limits (world over suite).
        area_m2: The map's free area, m².
    """

    label: str
    world: str
    generated: bool
    poses: tuple[Pose, ...]
    limits: RunLimits
    area_m2: float


def materialise(entry: SuiteWorld, cache_dir: Path) -> Path | None:
    """Write a generated world into ``cache_dir/worlds/<label>/`` (only files whose bytes changed).

    Returns:
        The folder, or None for a shipped world.

    Raises:
        ConfigError: the generator refused the arguments, or the folder cannot be written.
    """
    if entry.generate is None:
        return None
    g = entry.generate
    try:
        world = generate_world(g.kind, g.area_m2, g.seed)
    except GenerationError as exc:
        raise ConfigError(f"suite world {entry.label}: {exc}") from exc
    note = f"Generated by: cogmap world generate --kind {g.kind} --area-m2 {g.area_m2:g} --seed {g.seed}"
    files = world_files(world.name, solid=world.solid, tall_solid=world.tall_solid, resolution_m=world.resolution_m,
                        starts=world.starts, objects=world.objects, note=note)
    folder = cache_dir / "worlds" / entry.label
    try:
        for file_name, data in files.items():
            path = folder / file_name
            if not path.is_file() or path.read_bytes() != data:
                write_atomic(path, data)
    except OSError as exc:
        raise ConfigError(f"cannot write the generated world {entry.label} into {folder}: {exc}") from exc
    return folder


def prepare(suite: Suite, cache_dir: Path, *, starts: int | None = None) -> list[WorldRun]:
    """Every world of ``suite`` ready to run: generated worlds written, start poses chosen.

    Args:
        suite: The suite.
        cache_dir: Cache folder (generated worlds go under ``worlds/``).
        starts: Starts per world, overriding the suite's and the worlds' own.

    Raises:
        ConfigError: a world cannot be generated or loaded.
    """
    out = []
    for entry in suite.worlds:
        folder = materialise(entry, cache_dir)
        where = str(folder) if folder is not None else str(entry.name)
        try:
            world = load_world(where)
        except WorldError as exc:
            raise ConfigError(f"suite world {entry.label}: {exc}") from exc
        available = tuple(entry.poses) if entry.poses else (world.starts or (default_start(world),))
        count = starts or entry.starts or suite.starts
        out.append(WorldRun(entry.label, where, folder is not None, available[:count], entry.limits.over(suite.limits),
                            world.free_area_m2))
    return out


def adhoc_suite(worlds: list[str], *, starts: int, planners: list[str]) -> Suite:
    """The suite of ``--worlds A,B --starts N --planners P,Q`` (shipped worlds).

    Raises:
        ConfigError: an unknown world or planner.
    """
    try:
        return Suite.model_validate({"planners": planners, "starts": starts,
                                     "worlds": [{"name": name} for name in worlds]})
    except ValidationError as exc:
        raise ConfigError(describe_validation_error(exc)) from exc
