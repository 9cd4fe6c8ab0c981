"""Errors of the motion service.

Nothing here does I/O; the adapter turns these into log lines, the core raises them for requests it
cannot honour.
"""

from __future__ import annotations

from schemas.errors import CogmapError


class MotionError(CogmapError):
    """Base class of every error the motion service raises on purpose."""


class UnexpectedMessage(MotionError):
    """The adapter received a message class it does not subscribe to."""
