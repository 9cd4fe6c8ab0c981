"""``python -m services.perception``: run the perception service."""

from __future__ import annotations

import sys

from runtime.settings import service_main
from services.perception.adapter import build
from services.perception.config import PerceptionConfig


def main(argv: list[str] | None = None) -> int:
    """Run the perception service until SIGTERM/SIGINT."""
    return service_main(
        "perception", PerceptionConfig, build, argv,
        description="cogmap perception: camera rig -> panorama -> view id (SSIM), lidar -> free sectors",
    )


if __name__ == "__main__":
    sys.exit(main())
