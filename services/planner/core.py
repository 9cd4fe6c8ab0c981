"""The planner core: one decision from the map, the belief state and the mission.

Pure: no bus, clock, files, logging or global RNG. Strategies are plain callables chosen by name
(``PlannerConfig.strategy``) from ``STRATEGIES``: ``"aif"`` (expected free energy, ``aif``) and
``"frontier"`` (the explore_lite-like baseline, the ``frontier`` package). Both return a ``Plan``;
the adapter turns it into ``Decision`` and ``MoveTo`` and stamps the latency.
"""

from __future__ import annotations

from services.planner.aif import plan_aif
from services.planner.config import PlannerConfig
from services.planner.errors import UnknownStrategy
from services.planner.frontier import plan_frontier
from services.planner.plan import Plan, PlanContext, PlanningStrategy

STRATEGIES: dict[str, PlanningStrategy] = {"aif": plan_aif, "frontier": plan_frontier}
"""Planning strategies by configuration name."""


def decide(ctx: PlanContext, config: PlannerConfig) -> Plan:
    """Decide with the configured strategy.

    Raises:
        UnknownStrategy: ``config.strategy`` names no registered strategy.

    Examples:
        >>> from schemas.base import Pose2D
        >>> from schemas.belief import BeliefState
        >>> from services.planner.graph import PlaceGraph
        >>> from services.planner.plan import Goal
        >>> g = PlaceGraph(3)
        >>> b = BeliefState(seq=0, step=1, map_seq=0, current_place_id=0, confidence=1.0, entropy_nats=0.0,
        ...                 believed=Pose2D(x_m=0.0, y_m=0.0), localised=True, place_count=0, view_count=0)
        >>> decide(PlanContext(g, b, Goal("explore")), PlannerConfig()).action  # not in the map: STAY
        2
    """
    strategy = STRATEGIES.get(config.strategy)
    if strategy is None:
        raise UnknownStrategy(f"strategy {config.strategy!r} is not one of {sorted(STRATEGIES)}")
    return strategy(ctx, config)
