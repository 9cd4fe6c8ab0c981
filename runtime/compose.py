"""Compose files: which services a composition runs, with which parameters and restart policy.

A compose file is TOML::

    name = "sim"                      # composition name (``cogmap ps``/``down`` use it)
    robot_id = "tb3"

    [router]                          # omit or enabled = false to join a router elsewhere
    listen = ["tcp/127.0.0.1:7447"]   # port 0 picks a free port
    connect = []                      # other routers to link to (a robot's services split over hosts)

    [restart]                         # defaults for every service
    policy = "on-failure"             # "always" | "on-failure" | "never"
    max_restarts = 5
    backoff_initial_s = 0.5
    backoff_max_s = 5.0
    watchdog_s = 30.0                 # no health for this long: killed and restarted (0: off)

    [security]                        # the secure profile (compose/secure.toml)
    enabled = true                    # per-service passwords and the router's access control
    tls = false                       # also a tls/ endpoint for remote modules

    [robot]                           # optional: radius_m, step_m, sector_count, rig for every service
    [services.simulator]              # module defaults to services.<name>; robot_id to the composition's
    [services.simulator.params]       # the service's configuration (its pydantic model)
    world = "warehouse_small"

Compose files never name key expressions: services derive them from the message classes.
"""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from schemas.errors import ConfigError, describe_validation_error
from schemas.robot import RobotBody

COMPOSE_DIR = Path(__file__).resolve().parents[1] / "compose"


class RestartPolicy(BaseModel):
    """When and how fast a crashed child is restarted."""

    model_config = ConfigDict(extra="forbid")

    policy: Literal["always", "on-failure", "never"] = "on-failure"
    max_restarts: int = Field(default=5, ge=0)
    backoff_initial_s: float = Field(default=0.5, ge=0)
    backoff_max_s: float = Field(default=5.0, ge=0)
    reset_after_s: float = Field(default=30.0, gt=0, description="Uptime after which the restart count resets.")
    watchdog_s: float = Field(default=30.0, ge=0, description="A service whose health beats stop this long is "
                              "killed and restarted (0: never).")


class RouterSpec(BaseModel):
    """The composition's own router process."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = True
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = Field(default_factory=list, description="Other routers this one links to, router to "
                               "router (e.g. tcp/ROBOT_HOST:7447): the services of both share one key space.")
    config: dict[str, Any] = Field(default_factory=dict, description="Raw zenoh config paths (auth, ACL, TLS).")


class SecuritySpec(BaseModel):
    """The secure profile: per-service credentials, the router's access control, optional TLS."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = False
    tls: bool = Field(default=False, description="Also listen on a tls/ endpoint for remote modules.")
    tls_hosts: list[str] = Field(default_factory=list, description="Host names or addresses, besides localhost "
                                 "and 127.0.0.1, that the router's certificate names (what remote modules dial).")


class ServiceEntry(BaseModel):
    """One service of a composition."""

    model_config = ConfigDict(extra="forbid")

    module: str = ""
    enabled: bool = True
    params: dict[str, Any] = Field(default_factory=dict)
    restart: RestartPolicy | None = None
    user: str | None = None
    password: str | None = None
    args: list[str] = Field(default_factory=list)
    publishes: list[str] | None = Field(default=None, description="Secure profile: key prefixes (after "
                                        "cogmap/<robot>/) it may publish on; default: its own service's.")
    robot_id: str | None = Field(default=None, pattern=r"^[a-z0-9][a-z0-9_\-]*$",
                                 description="The robot this service belongs to (default: the composition's): "
                                 "its keys are cogmap/<robot_id>/..., and in the secure profile the only ones it "
                                 "may publish, serve or declare a token on.")
    bus_name: str | None = Field(default=None, pattern=r"^[a-z0-9][a-z0-9_\-]*$",
                                 description="The name the service declares on the bus (token, health key), when "
                                 "it is neither the entry's name nor given by a services.<name> module.")


class Compose(BaseModel):
    """A whole composition."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(default="cogmap", pattern=r"^[a-z0-9][a-z0-9_\-]*$")
    robot_id: str = Field(default="tb3", pattern=r"^[a-z0-9][a-z0-9_\-]*$")
    router: RouterSpec = Field(default_factory=RouterSpec)
    restart: RestartPolicy = Field(default_factory=RestartPolicy)
    security: SecuritySpec = Field(default_factory=SecuritySpec)
    robot: RobotBody | None = Field(default=None, description="The robot's size and action model, given to "
                                    "every service as its 'body' parameter (a service's own 'body' wins).")
    services: dict[str, ServiceEntry] = Field(default_factory=dict)

    def module_of(self, name: str) -> str:
        """The Python module that runs service ``name``."""
        return self.services[name].module or f"services.{name}"

    def robot_of(self, name: str) -> str:
        """The robot service ``name`` belongs to."""
        return self.services[name].robot_id or self.robot_id

    def bus_name_of(self, name: str) -> str:
        """Service ``name``'s own name on the bus (its liveliness token, its health key).

        The entry's ``bus_name`` if given; else a ``services.<kind>`` module is ``<kind>`` whatever the
        entry is called (``planner_r2`` runs a ``planner``), and any other module goes by the entry's name.
        """
        entry = self.services[name]
        if entry.bus_name:
            return entry.bus_name
        parts = self.module_of(name).split(".")
        return parts[1] if len(parts) == 2 and parts[0] == "services" else name

    def params_of(self, name: str) -> dict[str, Any]:
        """The parameters service ``name`` starts with: its own, plus the composition's ``robot`` as ``body``."""
        params = dict(self.services[name].params)
        if self.robot is not None:
            params.setdefault("body", self.robot.model_dump())
        return params

    def restart_of(self, name: str) -> RestartPolicy:
        """The restart policy of service ``name``."""
        return self.services[name].restart or self.restart


def service_config_model(module: str) -> type[BaseModel] | None:
    """The configuration model a service module declares, so a run can validate it before starting it.

    A service package declares ``CONFIG_MODEL`` in its ``config`` module (``services.planner.config``);
    a module without one (a test service, a remote module's stand-in) returns None and is not checked.
    The module is named by the composition, as the supervisor names it to ``python -m``: runtime never
    imports a service by itself.
    """
    name = f"{module}.config"
    try:
        config = importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and name.startswith(exc.name):
            return None  # no such module: nothing declared
        raise
    model = getattr(config, "CONFIG_MODEL", None)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def resolve_compose_path(path_or_name: str | Path) -> Path:
    """A compose file by path, or by name in the repository's ``compose/`` folder."""
    path = Path(path_or_name)
    if path.is_file():
        return path
    candidate = COMPOSE_DIR / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    if candidate.is_file():
        return candidate
    known = ", ".join(sorted(p.stem for p in COMPOSE_DIR.glob("*.toml")))
    raise ConfigError(f"no compose file {str(path_or_name)!r} (a path, or one of: {known})")


def load_compose(path_or_name: str | Path) -> Compose:
    """Read and validate a compose file.

    Raises:
        ConfigError: the file is missing, not TOML, or does not validate (the message names the key).
    """
    path = resolve_compose_path(path_or_name)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    try:
        return Compose.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {describe_validation_error(exc)}") from exc
