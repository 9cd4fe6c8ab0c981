"""Physical bounds of the wire contract: what no honest message can exceed, whatever the world.

A payload can be well typed and still absurd: a pose 1e308 m away, a step of 2**63 - 1, a novelty
larger than a lidar can see. Such values do not crash a decoder; they freeze or poison a core
(a search that grows with the square of a displacement, an overflow to infinity and then NaN).
The message fields therefore carry these generous absolute limits, so an absurd value is rejected
at the bus boundary and counted like a malformed payload. Limits that depend on what came before
(a step within a window of the last one, an odometry jump within what the robot can drive in the
elapsed ticks) are checked by the adapters (``InputRejected``), through the same counters.

Pure data: pydantic and the standard library only.
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field

MAX_EXTENT_M = 1.0e5
"""Largest |x| or |y| of any pose or point, metres (100 km: far beyond any building)."""
MAX_ANGLE_RAD = 1.0e4
"""Largest |angle|, radians (angles are usually wrapped; this only keeps trigonometry meaningful)."""
MAX_DISTANCE_M = 1.0e7
"""Largest distance driven or measured along a path, metres."""
MAX_DURATION_S = 1.0e9
"""Largest duration or simulated time, seconds (30 years)."""
MAX_SPEED_MPS = 100.0
"""Largest linear speed a wheel odometry may report, m/s."""
MAX_TURN_RATE_RADPS = 1000.0
"""Largest turn rate a wheel odometry may report, rad/s."""
MAX_RANGE_M = 100.0
"""Largest lidar range, metres (2-D lidars reach 12-40 m; the limit leaves room)."""
MAX_NOVELTY_M2 = math.pi * MAX_RANGE_M**2
"""Largest area one lidar sweep can reveal, m²: a disc of ``MAX_RANGE_M``."""
MAX_AREA_M2 = 4.0 * MAX_EXTENT_M**2
"""Largest area of anything in the extent, m²."""
MAX_COUNT = 2**40
"""Largest step, sequence number, tick or id (a tick every 0.1 s for 3,000 years)."""
MAX_PLACES = 1_000_000
"""Largest number of places or edges in one map message."""
MAX_NATS = 1.0e9
"""Largest magnitude of a free-energy term, nats."""

Metres = Annotated[float, Field(ge=-MAX_EXTENT_M, le=MAX_EXTENT_M)]
"""A coordinate, metres, within the extent."""
Radians = Annotated[float, Field(ge=-MAX_ANGLE_RAD, le=MAX_ANGLE_RAD)]
"""An angle, radians."""
Count = Annotated[int, Field(ge=0, le=MAX_COUNT)]
"""A step, sequence number, tick or id; never negative."""
OptionalId = Annotated[int, Field(ge=-1, le=MAX_COUNT)]
"""An id, -1 for none."""
Nats = Annotated[float, Field(ge=-MAX_NATS, le=MAX_NATS)]
"""A free-energy term, nats."""
