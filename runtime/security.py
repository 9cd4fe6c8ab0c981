"""Authentication, access control and TLS for a composition (the ``secure`` profile).

- **Authentication**: every process logs in to the router with its own user name (the service
  name; ``operator`` for the CLI and the harness) and a random password generated per run. The
  router's user file is written with mode 0600 in the run folder; children get their password in
  the ``COGMAP_ZENOH_PASSWORD`` environment variable, never on the command line.
- **Access control** (enforced on the router, default deny): a service may publish only on its own
  keys (so only the planner publishes goals, only motion velocity commands, only the simulator
  ground truth), may subscribe to every message key except ``sim/truth``, may answer and ask
  queries on message keys except truth, and may declare only its own liveliness token. The
  ``operator`` may do everything (it is the evaluator and the person at the keyboard).
- **TLS**: ``make_certificates`` creates a CA and a server certificate for ``localhost`` and
  ``127.0.0.1`` with the ``openssl`` command; the router then also listens on a ``tls/`` endpoint that
  remote modules join with ``--root-ca``.
"""

from __future__ import annotations

import os
import secrets
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from schemas import REGISTRY
from schemas.errors import ConfigError
from schemas.health import Health
from schemas.simulator import TruthState

OPERATOR = "operator"
ROUTER_USER = "router"
ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply", "liveliness_token",
                "declare_liveliness_subscriber", "liveliness_query"]
PUBLISH_PREFIXES = {
    "simulator": ["sim"],
    "perception": ["perception"],
    "belief": ["belief"],
    "planner": ["planner"],
    "motion": ["motion"],
}


@dataclass(frozen=True)
class Credentials:
    """User names and passwords of one composition, and the router's user file."""

    passwords: dict[str, str]
    users_file: Path

    def password(self, user: str) -> str:
        """The password of ``user``."""
        try:
            return self.passwords[user]
        except KeyError as exc:
            raise ConfigError(f"no credentials for user {user!r}; have {sorted(self.passwords)}") from exc


def make_credentials(users: list[str], secrets_dir: Path) -> Credentials:
    """Random passwords for ``users`` (plus the router and the operator), written to a 0600 file."""
    secrets_dir.mkdir(parents=True, exist_ok=True)
    os.chmod(secrets_dir, 0o700)
    passwords = {u: secrets.token_urlsafe(18) for u in [ROUTER_USER, OPERATOR, *users]}
    path = secrets_dir / "users.txt"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.writelines(f"{u}:{p}\n" for u, p in passwords.items() if u != ROUTER_USER)
    return Credentials(passwords, path)


def read_credentials(users_file: Path) -> Credentials:
    """Credentials from a ``user:password`` file (a remote module reads the operator's copy)."""
    passwords = {}
    for line in users_file.read_text().splitlines():
        user, sep, password = line.partition(":")
        if sep:
            passwords[user] = password
    return Credentials(passwords, users_file)


def readable_keys(robot_id: str) -> list[str]:
    """Every message key an agent service may subscribe to or query: all but ground truth."""
    keys = sorted(cls.key(robot_id) for cls in REGISTRY.values() if cls not in (TruthState, Health))
    return keys + [f"cogmap/{robot_id}/*/health/v1"]


def access_control(robot_id: str, services: list[str], *, publishes: dict[str, list[str]] | None = None
                   ) -> dict[str, Any]:
    """The router's ``access_control`` configuration for ``services`` (user = service name).

    ``publishes`` overrides the key prefixes a service may publish on (default ``PUBLISH_PREFIXES``).
    """
    root = f"cogmap/{robot_id}"
    read = readable_keys(robot_id)
    rules: list[dict[str, Any]] = [
        {"id": "operator_all", "messages": ALL_MESSAGES, "flows": ["ingress", "egress"], "permission": "allow",
         "key_exprs": ["cogmap/**"]},
        {"id": "agents_subscribe", "messages": ["declare_subscriber"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": read},
        {"id": "agents_receive", "messages": ["put"], "flows": ["egress"], "permission": "allow", "key_exprs": read},
        {"id": "agents_query", "messages": ["query", "reply", "declare_queryable"], "flows": ["ingress", "egress"],
         "permission": "allow", "key_exprs": read},
        {"id": "agents_liveliness", "messages": ["declare_liveliness_subscriber", "liveliness_query", "reply"],
         "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": [f"{root}/alive/**"]},
        {"id": "agents_tokens_seen", "messages": ["liveliness_token"], "flows": ["egress"], "permission": "allow",
         "key_exprs": [f"{root}/alive/**"]},
    ]
    subjects = [{"id": OPERATOR, "usernames": [OPERATOR]}]
    policies = [{"id": "operator", "rules": ["operator_all"], "subjects": [OPERATOR]}]
    common = ["agents_subscribe", "agents_receive", "agents_query", "agents_liveliness", "agents_tokens_seen"]
    for name in services:
        prefixes = (publishes or {}).get(name) or PUBLISH_PREFIXES.get(name, [name])
        rules.append({"id": f"{name}_publish", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                      "key_exprs": [f"{root}/{p}/**" for p in prefixes] + [f"{root}/{name}/health/**"]})
        rules.append({"id": f"{name}_token", "messages": ["liveliness_token"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": [f"{root}/alive/{name}"]})
        subjects.append({"id": name, "usernames": [name]})
        policies.append({"id": name, "rules": [*common, f"{name}_publish", f"{name}_token"], "subjects": [name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_security_config(robot_id: str, services: list[str], creds: Credentials, *,
                           tls: dict[str, str] | None = None, publishes: dict[str, list[str]] | None = None
                           ) -> dict[str, Any]:
    """Raw zenoh config paths for a router with authentication, access control and optional TLS."""
    config: dict[str, Any] = {
        "transport/auth/usrpwd": {"user": ROUTER_USER, "password": creds.password(ROUTER_USER),
                                  "dictionary_file": str(creds.users_file)},
        "access_control": access_control(robot_id, services, publishes=publishes),
    }
    if tls is not None:
        config["transport/link/tls"] = {"listen_certificate": tls["server_cert"],
                                        "listen_private_key": tls["server_key"]}
    return config


def make_certificates(out_dir: Path) -> dict[str, str]:
    """A CA and a server certificate for ``localhost`` / ``127.0.0.1`` (EC P-256), made with openssl.

    Returns:
        Paths: ``ca_cert``, ``server_cert``, ``server_key``.

    Raises:
        ConfigError: openssl is missing or failed.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"ca_cert": out_dir / "ca.pem", "ca_key": out_dir / "ca.key", "server_cert": out_dir / "server.pem",
             "server_key": out_dir / "server.key", "csr": out_dir / "server.csr", "ext": out_dir / "server.ext"}
    paths["ext"].write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    steps = [
        ["openssl", "ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", paths["ca_key"]],
        ["openssl", "req", "-x509", "-new", "-key", paths["ca_key"], "-sha256", "-days", "365", "-subj",
         "/CN=cogmap-ca", "-out", paths["ca_cert"]],
        ["openssl", "ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", paths["server_key"]],
        ["openssl", "req", "-new", "-key", paths["server_key"], "-subj", "/CN=localhost", "-out", paths["csr"]],
        ["openssl", "x509", "-req", "-in", paths["csr"], "-CA", paths["ca_cert"], "-CAkey", paths["ca_key"],
         "-CAcreateserial", "-days", "365", "-sha256", "-extfile", paths["ext"], "-out", paths["server_cert"]],
    ]
    for step in steps:
        try:
            subprocess.run([str(s) for s in step], check=True, capture_output=True, timeout=30)
        except FileNotFoundError as exc:
            raise ConfigError("TLS needs the openssl command, which is not installed") from exc
        except subprocess.CalledProcessError as exc:
            raise ConfigError(f"openssl failed: {exc.stderr.decode(errors='replace')[:300]}") from exc
    for key in ("ca_key", "server_key"):
        os.chmod(paths[key], 0o600)
    return {k: str(v) for k, v in paths.items() if k in ("ca_cert", "server_cert", "server_key")}
