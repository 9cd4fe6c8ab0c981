"""Errors of the worlds package: maps, start poses and scenarios that cannot be loaded."""

from schemas.errors import CogmapError


class WorldsError(CogmapError):
    """Base class of every error the worlds package raises on purpose."""


class WorldError(WorldsError):
    """A world (map yaml, image, object list or start poses) cannot be loaded."""


class ScenarioError(WorldsError):
    """A scenario file is missing or invalid; the message names the bad entry."""


class GenerationError(WorldsError):
    """A world cannot be generated from the given kind, area and seed."""
