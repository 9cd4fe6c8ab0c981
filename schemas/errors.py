"""The root of every cogmap error, and how configuration errors are worded."""

from pydantic import ValidationError


class CogmapError(Exception):
    """Base class of every error cogmap raises on purpose."""


class ConfigError(CogmapError):
    """A configuration value or file is invalid; the message names the value and what was expected."""


def describe_validation_error(exc: ValidationError) -> str:
    """One line naming every bad key and what was wrong with it: ``a.b: msg; c: msg``."""
    return "; ".join(f"{'.'.join(map(str, e['loc'])) or '(top)'}: {e['msg']}" for e in exc.errors())


class InputRejected(CogmapError):
    """A well-formed message whose values make no sense here: it is counted and dropped.

    For example a step far outside the window of the last one, or an odometry jump the robot cannot
    drive in the elapsed ticks. The service loop counts it in ``Health.rejected`` under
    ``<key>|<kind>``, like a malformed payload; the adapter raises it before changing any state.

    Args:
        text: What was wrong, with the values.
        kind: Short stable label for the health counters (``"bounds"``, ``"step_window"``...).
    """

    def __init__(self, text: str, *, kind: str = "bounds"):
        super().__init__(text)
        self.kind = kind


class ServiceFailure(CogmapError):
    """The service cannot go on honestly (its disk is full or read-only, its state cannot be saved).

    The service loop reports the message in ``Health.error``, stops, and the process exits with
    ``EXIT_FAILED``; the supervisor does not restart it and the run stops with this one line.
    """


EXIT_CONFIG = 2
"""Exit code of a process that refused its configuration."""
EXIT_FAILED = 3
"""Exit code of a service that stopped on a ``ServiceFailure``: not restarted."""
