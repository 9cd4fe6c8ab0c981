"""``python -m services.motion``: run the motion service (see ``runtime.settings.service_main``)."""

from __future__ import annotations

import sys

from runtime.settings import service_main
from services.motion.adapter import build
from services.motion.config import MotionConfig


def main(argv: list[str] | None = None) -> int:
    """Run the motion service until SIGTERM/SIGINT."""
    return service_main("motion", MotionConfig, build, argv,
                        description="Potential-field motion controller: MoveTo in, one Twist per tick out.")


if __name__ == "__main__":
    sys.exit(main())
