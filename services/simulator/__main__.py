"""``python -m services.simulator``: run the simulator service."""

from runtime.settings import service_main
from services.simulator.adapter import build
from services.simulator.config import SimulatorConfig

if __name__ == "__main__":
    raise SystemExit(service_main("simulator", SimulatorConfig, build,
                                  description="cogmap simulator: warehouse world, lidar, cameras, odometry, "
                                              "lockstep or realtime clock"))
