"""Errors of the belief service."""

from schemas.errors import CogmapError


class BeliefError(CogmapError):
    """Base class of every error the belief service raises on purpose."""


class ObservationError(BeliefError):
    """An observation cannot be used (wrong sector count, unknown place id); the message says why."""


class CheckpointError(BeliefError):
    """A checkpoint file is unreadable, from another format version or from another configuration."""
