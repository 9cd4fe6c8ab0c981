"""Compose files: the composition's ``[robot]`` reaches every service's configuration, nested sections too."""

from pathlib import Path

from runtime.compose import load_compose
from schemas.robot import RobotBody
from services.belief.config import BeliefServiceConfig
from services.motion.config import MotionConfig
from services.perception.config import PerceptionConfig
from services.planner.config import PlannerConfig
from services.simulator.config import SimulatorConfig
from tests.conftest import REPO

CONFIGS = {"simulator": SimulatorConfig, "perception": PerceptionConfig, "belief": BeliefServiceConfig,
           "planner": PlannerConfig, "motion": MotionConfig}


def test_the_robot_table_is_every_services_body(tmp_path: Path) -> None:
    text = (REPO / "compose" / "sim.toml").read_text()
    text = text.replace("radius_m = 0.22", "radius_m = 0.3").replace("sector_count = 12", "sector_count = 8")
    path = tmp_path / "big.toml"
    path.write_text(text)
    compose = load_compose(path)
    want = RobotBody(radius_m=0.3, step_m=0.65, sector_count=8)
    for name, cls in CONFIGS.items():
        config = cls.model_validate(compose.params_of(name))
        assert config.body == want, name
    assert MotionConfig.model_validate(compose.params_of("motion")).controller.body == want
    assert PlannerConfig.model_validate(compose.params_of("planner")).frontier.body == want
    assert PerceptionConfig.model_validate(compose.params_of("perception")).sectors.body == want


def test_a_service_of_its_own_keeps_its_body(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('[robot]\nradius_m = 0.3\n[services.belief.params]\nbody = {radius_m = 0.25}\n[services.motion]\n')
    compose = load_compose(path)
    assert compose.params_of("belief")["body"] == {"radius_m": 0.25}
    assert compose.params_of("motion")["body"]["radius_m"] == 0.3


def test_a_service_module_declares_its_configuration_model():
    from runtime.compose import service_config_model
    from services.planner.config import PlannerConfig

    assert service_config_model("services.planner") is PlannerConfig
    assert service_config_model("tests.integration.echo_service") is None  # a module without a config package


def test_onboard_and_offboard_run_each_service_of_the_robot_once_and_alike():
    """A robot split over two hosts: every service runs on exactly one of them, with the same robot and body."""
    onboard, offboard = load_compose("onboard"), load_compose("offboard")
    on = {n for n, e in onboard.services.items() if e.enabled}
    off = {n for n, e in offboard.services.items() if e.enabled}
    assert on | off == set(CONFIGS) and not on & off
    assert onboard.robot_id == offboard.robot_id and onboard.robot == offboard.robot
    assert onboard.name != offboard.name and onboard.router.enabled and offboard.router.enabled
    assert offboard.router.connect == [] and onboard.router.listen == ["tcp/127.0.0.1:7447"]


def test_a_compose_file_names_the_routers_its_router_links_to(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('name = "edge"\n[router]\nlisten = ["tcp/127.0.0.1:0"]\nconnect = ["tcp/10.0.0.1:7447"]\n')
    assert load_compose(path).router.connect == ["tcp/10.0.0.1:7447"]
    assert load_compose("sim").router.connect == []
