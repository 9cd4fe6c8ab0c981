"""``python -m services.belief``: run the belief service."""

from runtime.settings import service_main
from services.belief.adapter import build
from services.belief.config import BeliefServiceConfig

if __name__ == "__main__":
    raise SystemExit(service_main("belief", BeliefServiceConfig, build,
                                  description="Belief over topological places: inference, learning, map expansion."))
