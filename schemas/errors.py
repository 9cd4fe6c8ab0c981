"""The root of every cogmap error, and how configuration errors are worded."""

from pydantic import ValidationError


class CogmapError(Exception):
    """Base class of every error cogmap raises on purpose."""


class ConfigError(CogmapError):
    """A configuration value or file is invalid; the message names the value and what was expected."""


def describe_validation_error(exc: ValidationError) -> str:
    """One line naming every bad key and what was wrong with it: ``a.b: msg; c: msg``."""
    return "; ".join(f"{'.'.join(map(str, e['loc'])) or '(top)'}: {e['msg']}" for e in exc.errors())
