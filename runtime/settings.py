"""Service settings and the shared ``main`` of every service process.

Precedence: model defaults < ``--config FILE.toml`` < ``--params-json`` (the supervisor's) <
``--set dotted.key=value``. The resolved configuration is logged once at INFO. A bad value is a
``ConfigError`` naming the key and what was expected.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from runtime.bus import Bus, ZenohBus
from runtime.service import Handler, ServiceSpec, run_lanes, run_service
from runtime.zconfig import ZenohSettings
from schemas.errors import EXIT_CONFIG, EXIT_FAILED, CogmapError, ConfigError, describe_validation_error
from schemas.health import Health

log = logging.getLogger(__name__)
C = TypeVar("C", bound=BaseModel)


def parse_value(text: str) -> Any:
    """Parse a ``--set`` value as TOML (numbers, booleans, strings, arrays), else keep the string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def set_dotted(tree: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``tree["a"]["b"] = value`` for ``dotted == "a.b"``, creating tables on the way."""
    parts = dotted.split(".")
    node = tree
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: {part!r} is a value, not a table")
        node = child
    node[parts[-1]] = value


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``override`` into a copy of ``base``."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def build_config(cls: type[C], layers: Sequence[dict[str, Any]], *, what: str) -> C:
    """Validate the merge of ``layers`` as ``cls``, raising ``ConfigError`` with the bad keys."""
    merged: dict[str, Any] = {}
    for layer in layers:
        merged = merge(merged, layer)
    try:
        return cls.model_validate(merged)
    except ValidationError as exc:
        raise ConfigError(f"invalid {what} configuration: {describe_validation_error(exc)}") from exc


def add_connection_args(parser: argparse.ArgumentParser) -> None:
    """The connection flags every cogmap process shares."""
    parser.add_argument("--robot-id", default=os.environ.get("COGMAP_ROBOT_ID", "tb3"), help="robot id (key prefix)")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="router endpoint, repeatable (default tcp/127.0.0.1:7447)")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT", help="endpoint to listen on (peer mode)")
    parser.add_argument("--mode", choices=["client", "peer"], default="client", help="zenoh session mode")
    parser.add_argument("--user", default=os.environ.get("COGMAP_ZENOH_USER"), help="usrpwd user name")
    parser.add_argument("--password", default=os.environ.get("COGMAP_ZENOH_PASSWORD"), help="usrpwd password")
    parser.add_argument("--root-ca", default=None, help="CA certificate for tls/ endpoints")


def zenoh_settings_from_args(args: argparse.Namespace) -> ZenohSettings:
    """``ZenohSettings`` from the shared connection flags."""
    kwargs: dict[str, Any] = {"mode": args.mode, "listen": args.listen or []}
    if args.connect:
        kwargs["connect"] = args.connect
    if args.user:
        kwargs["user"] = args.user
        kwargs["password"] = args.password or ""
    if args.root_ca:
        kwargs["root_ca_certificate"] = args.root_ca
    return ZenohSettings(**kwargs)


def service_main(
    name: str,
    config_cls: type[C],
    build: Callable[[C, Bus], tuple[ServiceSpec, Handler]],
    argv: Sequence[str] | None = None,
    *,
    description: str = "",
) -> int:
    """Parse flags, open the bus, build the adapter and run it until SIGTERM/SIGINT.

    Args:
        name: Service name.
        config_cls: The service's pydantic configuration model.
        build: Makes ``(spec, handler)`` from the configuration and the open bus.
        argv: Command-line arguments (``sys.argv[1:]`` if None).
        description: ``--help`` text.

    Returns:
        The process exit code: 0 on a clean stop, 2 (``EXIT_CONFIG``) on a configuration error, 3
        (``EXIT_FAILED``) when the service stopped on a ``ServiceFailure`` or could not be built (its
        state cannot be read or written): the supervisor does not restart it.
    """
    parser = argparse.ArgumentParser(prog=f"python -m services.{name}", description=description)
    add_connection_args(parser)
    parser.add_argument("--config", type=Path, help=f"TOML file with the {name} configuration")
    parser.add_argument("--params-json", default="{}", help="configuration as JSON (used by the supervisor)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one configuration value, e.g. --set influence_radius_m=0.6")
    parser.add_argument("--log-level", default=os.environ.get("COGMAP_LOG_LEVEL", "INFO"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format=f"%(asctime)s {name} %(levelname)s %(name)s: %(message)s")
    try:
        layers: list[dict[str, Any]] = []
        if args.config:
            layers.append(tomllib.loads(args.config.read_text()))
        layers.append(json.loads(args.params_json))
        overrides: dict[str, Any] = {}
        for item in args.set:
            key, sep, value = item.partition("=")
            if not sep:
                raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
            set_dotted(overrides, key, parse_value(value))
        layers.append(overrides)
        config = build_config(config_cls, layers, what=name)
    except (ConfigError, OSError, tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        log.error("%s", exc)
        return EXIT_CONFIG
    log.info("%s configuration: %s", name, config.model_dump_json())
    with ZenohBus.open(zenoh_settings_from_args(args), robot_id=args.robot_id) as bus:
        try:
            spec, handler = build(config, bus)
        except CogmapError as exc:
            return _fail_at_start(bus, name, str(exc))
        lanes = getattr(handler, "lanes", None)
        extra = lanes() if lanes is not None else []
        if extra:
            counters = run_lanes(bus, spec, handler, extra, bus.for_robot)
        else:
            counters = run_service(bus, spec, handler)
    return EXIT_FAILED if counters.failure else 0


def _fail_at_start(bus: Bus, name: str, text: str) -> int:
    """Report a service that cannot be built (one log line, ``Health.error``, the beat pipe); ``EXIT_FAILED``."""
    line = f"{name}: {text}"
    log.error("%s; the service does not start", line)
    bus.publish(Health(service=name, pid=os.getpid(), uptime_s=0.0, handled=0, published=0, rejected_total=0,
                       dropped=0, handler_errors=0, inbox_depth=0, handle_ms_p50=0.0, handle_ms_max=0.0,
                       error=line[:500]), service=name)
    fd = os.environ.get("COGMAP_HEARTBEAT_FD", "")
    if fd.isdigit():
        try:
            os.write(int(fd), b"F" + line.replace("\n", " ").encode()[:2000] + b"\n")
        except OSError:
            pass
    return EXIT_FAILED
