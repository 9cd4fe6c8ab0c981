"""``cogmap bench chaos``: kill each service and the router during an exploration (target: all recovered, 0 lost)."""

from evaluation.chaos import main

__all__ = ["main"]
