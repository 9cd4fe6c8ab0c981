"""``python -m services.planner``: run the planner service."""

from __future__ import annotations

import sys

from runtime.settings import service_main
from services.planner.adapter import build
from services.planner.config import PlannerConfig

if __name__ == "__main__":
    sys.exit(service_main("planner", PlannerConfig, build,
                          description="cogmap planner: active-inference MCTS or frontier exploration"))
