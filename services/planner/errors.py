"""Errors the planner raises on purpose (its core and its adapter)."""

from __future__ import annotations

from schemas.errors import CogmapError


class PlannerError(CogmapError):
    """Base class of every planner error."""


class UnknownPlace(PlannerError):
    """A place id the planner's map mirror does not hold."""


class UnknownStrategy(PlannerError):
    """The configured planning strategy is not registered."""


class NoPathFound(PlannerError):
    """A* found no path on the occupancy grid to the requested cell."""
