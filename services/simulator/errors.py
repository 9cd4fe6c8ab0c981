"""Errors of the simulator service (a world or scenario that cannot be loaded raises ``worlds.errors``)."""

from schemas.errors import CogmapError


class SimulatorError(CogmapError):
    """Base class of every error the simulator raises on purpose."""


class PoseError(SimulatorError):
    """A requested pose is outside the map or inside an obstacle."""


class CheckpointError(SimulatorError):
    """A checkpoint exists but no intact generation of it can be read."""


class NoCameraError(SimulatorError):
    """A picture was asked of a rig without cameras."""
