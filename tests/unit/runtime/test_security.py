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
