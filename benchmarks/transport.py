"""``cogmap bench transport``: round-trip latency and throughput through a router (target small p50 <= 0.5 ms)."""

from runtime.transport_bench import main

__all__ = ["main"]
