"""Authentication, access control and TLS for a composition (the ``secure`` profile).

- **Authentication**: every process logs in to the router with its own user name (the service
  name; ``operator`` for the CLI and the harness) and a random password generated per run. The
  router's user file is written with mode 0600 in the run folder; children get their password in
  the ``COGMAP_ZENOH_PASSWORD`` environment variable, never on the command line.
- **Access control** (enforced on the router, default deny): a service may publish only on its own
  keys (so only the planner publishes goals, only motion velocity commands, only the simulator
  ground truth), may subscribe to every message key except ``sim/truth``, may ask queries on
  message keys except truth, may declare a queryable and reply only on its own keys (only the
  simulator answers ``sim/camera``, only the belief ``belief/map_snapshot``: another user's forged
  reply never reaches the asker), and may declare only its own liveliness token. Its own keys are
  its **own robot's** (``cogmap/<its robot id>/...``): in a composition that runs services of
  several robots (a service's ``robot_id`` in the compose file), robot A's planner cannot publish
  goals, serve queries or declare a token under robot B's id; it may read every robot's keys of
  the composition but truth (planners of a fleet see each other). The ``operator`` may do
  everything (it is the evaluator and the person at the keyboard).
- **TLS**: ``make_certificates`` creates a CA and a server certificate for ``localhost``,
  ``127.0.0.1`` and any extra host names (``security.tls_hosts``, ``cogmap up --tls-host``) with the
  ``cryptography`` package; the router then also listens on a ``tls/`` endpoint that remote modules
  join with ``--root-ca``.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import re
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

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
_DNS_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")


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


def access_control(robot_id: str, services: list[str], *, publishes: dict[str, list[str]] | None = None,
                   robot_of: dict[str, str] | None = None, service_of: dict[str, str] | None = None
                   ) -> dict[str, Any]:
    """The router's ``access_control`` configuration for ``services`` (user = the compose entry's name).

    Args:
        robot_id: The composition's robot: every user's, unless ``robot_of`` says otherwise.
        services: The user names, one per service of the composition.
        publishes: Per user, the key prefixes (after ``cogmap/<robot>/``) it may publish on (default
            ``PUBLISH_PREFIXES`` of its service).
        robot_of: Per user, the robot it belongs to: it may publish, serve and declare its token
            under that robot's id only.
        service_of: Per user, its service's name on the bus (liveliness token, health key, default
            prefixes), e.g. ``planner`` for a user ``planner_r2``; default the user name.
    """
    robot_of, service_of = robot_of or {}, service_of or {}
    robots = list(dict.fromkeys([robot_id, *(robot_of.get(n, robot_id) for n in services)]))
    read = [key for robot in robots for key in readable_keys(robot)]
    alive = [f"cogmap/{robot}/alive/**" for robot in robots]
    rules: list[dict[str, Any]] = [
        {"id": "operator_all", "messages": ALL_MESSAGES, "flows": ["ingress", "egress"], "permission": "allow",
         "key_exprs": ["cogmap/**"]},
        {"id": "agents_subscribe", "messages": ["declare_subscriber"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": read},
        {"id": "agents_receive", "messages": ["put"], "flows": ["egress"], "permission": "allow", "key_exprs": read},
        {"id": "agents_ask", "messages": ["query"], "flows": ["ingress"], "permission": "allow", "key_exprs": read},
        {"id": "agents_hear_replies", "messages": ["reply"], "flows": ["egress"], "permission": "allow",
         "key_exprs": read},
        {"id": "agents_liveliness", "messages": ["declare_liveliness_subscriber", "liveliness_query", "reply"],
         "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": alive},
        {"id": "agents_tokens_seen", "messages": ["liveliness_token"], "flows": ["egress"], "permission": "allow",
         "key_exprs": alive},
    ]
    subjects = [{"id": OPERATOR, "usernames": [OPERATOR]}]
    policies = [{"id": "operator", "rules": ["operator_all"], "subjects": [OPERATOR]}]
    common = ["agents_subscribe", "agents_receive", "agents_ask", "agents_hear_replies", "agents_liveliness",
              "agents_tokens_seen"]
    for name in services:
        root, service = f"cogmap/{robot_of.get(name, robot_id)}", service_of.get(name, name)
        prefixes = (publishes or {}).get(name) or PUBLISH_PREFIXES.get(service, [service])
        own = [f"{root}/{p}/**" for p in prefixes]
        rules.append({"id": f"{name}_publish", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                      "key_exprs": own + [f"{root}/{service}/health/**"]})
        rules.append({"id": f"{name}_serve", "messages": ["declare_queryable", "reply"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": own})
        rules.append({"id": f"{name}_queried", "messages": ["query"], "flows": ["egress"], "permission": "allow",
                      "key_exprs": own})
        rules.append({"id": f"{name}_token", "messages": ["liveliness_token"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": [f"{root}/alive/{service}"]})
        subjects.append({"id": name, "usernames": [name]})
        policies.append({"id": name, "rules": [*common, f"{name}_publish", f"{name}_serve", f"{name}_queried",
                                               f"{name}_token"], "subjects": [name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_security_config(robot_id: str, services: list[str], creds: Credentials, *,
                           tls: dict[str, str] | None = None, publishes: dict[str, list[str]] | None = None,
                           robot_of: dict[str, str] | None = None, service_of: dict[str, str] | None = None
                           ) -> dict[str, Any]:
    """Raw zenoh config paths for a router with authentication, access control and optional TLS.

    ``publishes``, ``robot_of`` and ``service_of`` are ``access_control``'s.
    """
    config: dict[str, Any] = {
        "transport/auth/usrpwd": {"user": ROUTER_USER, "password": creds.password(ROUTER_USER),
                                  "dictionary_file": str(creds.users_file)},
        "access_control": access_control(robot_id, services, publishes=publishes, robot_of=robot_of,
                                         service_of=service_of),
    }
    if tls is not None:
        config["transport/link/tls"] = {"listen_certificate": tls["server_cert"],
                                        "listen_private_key": tls["server_key"]}
    return config


DEFAULT_TLS_HOSTS = ("localhost", "127.0.0.1")
CERTIFICATE_DAYS = 365


def _subject_alt_name(host: str) -> x509.GeneralName:
    """A SAN entry for ``host``: an IP address if it parses as one, else a DNS name.

    Raises:
        ConfigError: ``host`` is neither an IP address nor a valid DNS name.
    """
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        pass
    labels = host.rstrip(".").split(".")
    if not host or len(host) > 253 or not all(_DNS_LABEL.fullmatch(label) for label in labels):
        raise ConfigError(f"TLS host {host!r} is neither an IP address nor a DNS name")
    return x509.DNSName(host)


def _write_private(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` readable by its owner only (0600), created that way (never world-readable)."""
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def make_certificates(out_dir: Path, *, hosts: Sequence[str] = ()) -> dict[str, str]:
    """A CA and a server certificate for the router's ``tls/`` endpoint (EC P-256, SHA-256, one year).

    The server certificate names ``localhost`` and ``127.0.0.1`` plus ``hosts`` (host names or IP
    addresses a remote module will dial, e.g. ``--tls-host robot.lan``) as subject alternative names:
    a client accepts the router only under a name the certificate holds. The CA's private key is not
    kept (a new CA is made per run); the server key is written 0600.

    Args:
        out_dir: Folder for ``ca.pem``, ``server.pem`` and ``server.key`` (created 0700 if missing).
        hosts: Extra names or addresses for the server certificate.

    Returns:
        Paths: ``ca_cert``, ``server_cert``, ``server_key``.

    Raises:
        ConfigError: a host is neither an IP address nor a DNS name.
    """
    names = list(dict.fromkeys([*DEFAULT_TLS_HOSTS, *hosts]))
    san = x509.SubjectAlternativeName([_subject_alt_name(h) for h in names])
    out_dir.mkdir(parents=True, exist_ok=True)
    os.chmod(out_dir, 0o700)
    now = datetime.datetime.now(datetime.UTC)
    valid_from, valid_to = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=CERTIFICATE_DAYS)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "cogmap-ca")])
    ca_cert = (
        x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number()).not_valid_before(valid_from).not_valid_after(valid_to)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                     crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    server_key = ec.generate_private_key(ec.SECP256R1())
    server_cert = (
        x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, names[0])]))
        .issuer_name(ca_name).public_key(server_key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(valid_from).not_valid_after(valid_to)
        .add_extension(san, critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False, key_cert_sign=False,
                                     crl_sign=False, encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    paths = {"ca_cert": out_dir / "ca.pem", "server_cert": out_dir / "server.pem",
             "server_key": out_dir / "server.key"}
    paths["ca_cert"].write_bytes(ca_cert.public_bytes(serialization.Encoding.PEM))
    paths["server_cert"].write_bytes(server_cert.public_bytes(serialization.Encoding.PEM))
    _write_private(paths["server_key"], server_key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()))
    return {k: str(v) for k, v in paths.items()}
