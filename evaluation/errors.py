"""Errors of the evaluation tools (recording, replay)."""

from schemas.errors import CogmapError


class EvaluationError(CogmapError):
    """Base class of the evaluation tools' errors."""


class RecordingError(EvaluationError):
    """An MCAP recording cannot be written, opened or read (the message names the file)."""
