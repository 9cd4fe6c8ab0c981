"""Certificates of the secure profile, made in-process with the cryptography package."""

from __future__ import annotations

import ipaddress

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID

from runtime.security import make_certificates
from schemas.errors import ConfigError


def load(path):
    with open(path, "rb") as f:
        return x509.load_pem_x509_certificate(f.read())


def test_ca_and_server_certificate_chain_with_default_names(tmp_path):
    paths = make_certificates(tmp_path / "tls")
    assert set(paths) == {"ca_cert", "server_cert", "server_key"}
    ca, server = load(paths["ca_cert"]), load(paths["server_cert"])
    server.verify_directly_issued_by(ca)
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert not server.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert isinstance(ca.public_key(), ec.EllipticCurvePublicKey) and ca.public_key().curve.name == "secp256r1"
    san = server.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["localhost"]
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("127.0.0.1")]
    usage = server.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert ExtendedKeyUsageOID.SERVER_AUTH in usage
    key = serialization.load_pem_private_key((tmp_path / "tls" / "server.key").read_bytes(), password=None)
    assert key.public_key().public_numbers() == server.public_key().public_numbers()


def test_private_key_is_owner_only_and_ca_key_is_not_kept(tmp_path):
    paths = make_certificates(tmp_path / "tls")
    assert (tmp_path / "tls").stat().st_mode & 0o077 == 0
    assert (tmp_path / "tls" / "server.key").stat().st_mode & 0o777 == 0o600
    assert sorted(p.name for p in (tmp_path / "tls").iterdir()) == ["ca.pem", "server.key", "server.pem"]
    again = make_certificates(tmp_path / "tls")
    assert (tmp_path / "tls" / "server.key").stat().st_mode & 0o777 == 0o600
    assert load(again["ca_cert"]).serial_number != 0 and paths == again


def test_extra_hosts_become_subject_alternative_names(tmp_path):
    paths = make_certificates(tmp_path, hosts=["robot-7.lan", "192.168.1.20", "::1", "localhost"])
    san = load(paths["server_cert"]).extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["localhost", "robot-7.lan"]
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address(a) for a in ("127.0.0.1",
                                                                                          "192.168.1.20", "::1")]


@pytest.mark.parametrize("host", ["", "bad host", "-x.lan", "a..b", "x" * 64])
def test_a_malformed_host_is_a_config_error(tmp_path, host):
    with pytest.raises(ConfigError, match="neither an IP address nor a DNS name"):
        make_certificates(tmp_path, hosts=[host])


def test_tls_host_needs_a_tls_composition(capsys):
    from cli.compositions import main_up

    assert main_up(["sim", "--tls-host", "robot.lan"]) == 2


def test_each_users_own_keys_are_its_own_robots():
    from runtime.security import access_control

    acl = access_control("r1", ["planner", "planner_r2"], robot_of={"planner_r2": "r2"},
                         service_of={"planner_r2": "planner"})
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["planner_publish"]["key_exprs"] == ["cogmap/r1/planner/**", "cogmap/r1/planner/health/**"]
    assert rules["planner_r2_publish"]["key_exprs"] == ["cogmap/r2/planner/**", "cogmap/r2/planner/health/**"]
    assert rules["planner_r2_serve"]["key_exprs"] == ["cogmap/r2/planner/**"]
    assert rules["planner_r2_token"]["key_exprs"] == ["cogmap/r2/alive/planner"]
    read = rules["agents_subscribe"]["key_exprs"]
    assert any(k.startswith("cogmap/r1/") for k in read) and any(k.startswith("cogmap/r2/") for k in read)
    assert not any("sim/truth" in k for k in read)
    assert rules["agents_liveliness"]["key_exprs"] == ["cogmap/r1/alive/**", "cogmap/r2/alive/**"]
    single = access_control("tb3", ["planner"])
    assert {r["id"]: r for r in single["rules"]}["agents_liveliness"]["key_exprs"] == ["cogmap/tb3/alive/**"]


def test_a_service_entry_runs_as_its_robot_under_its_name_on_the_bus(tmp_path):
    from runtime.compose import load_compose
    from runtime.supervisor import Supervisor

    path = tmp_path / "c.toml"
    path.write_text('robot_id = "r1"\n[services.planner]\n[services.planner_r2]\nmodule = "services.planner"\n'
                    'robot_id = "r2"\n[services.echo]\nmodule = "tests.integration.echo_service"\n'
                    '[services.echo_r2]\nmodule = "tests.integration.echo_service"\nbus_name = "echo"\n'
                    'robot_id = "r2"\n')
    compose = load_compose(path)
    assert [compose.robot_of(n) for n in compose.services] == ["r1", "r2", "r1", "r2"]
    assert [compose.bus_name_of(n) for n in compose.services] == ["planner", "planner", "echo", "echo"]
    sup = Supervisor(compose, connect="tcp/127.0.0.1:1", run_dir=tmp_path / "run")
    argv = sup._service_argv("planner_r2")
    assert argv[argv.index("--robot-id") + 1] == "r2" and argv[argv.index("-m") + 1] == "services.planner"
    argv = sup._service_argv("echo")
    assert argv[argv.index("--robot-id") + 1] == "r1"
