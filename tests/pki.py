"""A throwaway CA and node certificates for zenoh's mutual TLS in tests (made with ``cryptography``, in the
test's temp dir). The same shape as the rig's (docs/ground.md "Rig set-up"): one CA, one certificate per
node whose common name is the node's name, the listener's carrying 127.0.0.1 as its subjectAltName."""

from __future__ import annotations

import datetime
import ipaddress
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from spero_onboard.ground.config import ZenohTls


@dataclass(frozen=True)
class Node:
    name: str
    certificate: Path
    private_key: Path
    root_ca: Path

    def tls(self, *, root_ca: Path | None = None) -> ZenohTls:
        return ZenohTls(root_ca=str(root_ca or self.root_ca), certificate=str(self.certificate),
                        private_key=str(self.private_key))  # fmt: skip


_LOOPBACK_NAMES = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    path.write_bytes(
        key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    )
    path.chmod(0o600)


class Ca:
    """``Ca(dir, "spero-test-ca").node("vehicle")`` -> a Node with files in ``dir``."""

    def __init__(self, directory: Path, name: str) -> None:
        self.dir = directory
        self.dir.mkdir(parents=True, exist_ok=True)
        self.name = name
        self._key = ec.generate_private_key(ec.SECP256R1())
        subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
        now = datetime.datetime.now(datetime.UTC)
        self.cert = (
            x509.CertificateBuilder()
            .subject_name(subject)
            .issuer_name(subject)
            .public_key(self._key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(days=1))
            .not_valid_after(now + datetime.timedelta(days=30))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(True, False, False, False, False, True, True, False, False), critical=True)
            .sign(self._key, hashes.SHA256())
        )
        self.path = self.dir / f"{name}.pem"
        self.path.write_bytes(self.cert.public_bytes(serialization.Encoding.PEM))

    def node(self, name: str) -> Node:
        key = ec.generate_private_key(ec.SECP256R1())
        now = datetime.datetime.now(datetime.UTC)
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(self.cert.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(days=1))
            .not_valid_after(now + datetime.timedelta(days=30))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(_LOOPBACK_NAMES), critical=False)
            .sign(self._key, hashes.SHA256())
        )
        cert_path = self.dir / f"{self.name}-{name}.pem"
        key_path = self.dir / f"{self.name}-{name}.key"
        cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_key(key_path, key)
        return Node(name, cert_path, key_path, self.path)


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
KEY_BYTES = b"0123456789abcdef-gcs-laptop-key-for-tests"


def rig_examples(tmp: Path) -> tuple[Path, Path]:
    """``examples/onboard.toml`` and ``examples/gcs-laptop.toml`` with the files the rig set-up makes
    (docs/ground.md) made in ``tmp`` (a CA, the Pi's and the laptop's certificates, the laptop's key on both
    sides) and the paths rewritten to them. Returns the two rewritten config files."""
    pi, laptop = tmp / "etc-spero-onboard", tmp / "laptop-config"
    ca = Ca(tmp / "ca", "ca")
    (pi / "tls").mkdir(parents=True)
    (pi / "ground-keys").mkdir()
    (laptop / "tls").mkdir(parents=True)
    pi_node, laptop_node = ca.node("spero1-pi"), ca.node("gcs-laptop")
    for where in (pi / "tls", laptop / "tls"):
        (where / "ca.pem").write_bytes(ca.path.read_bytes())
    for src, dst in ((pi_node, pi / "tls" / "spero1-pi"), (laptop_node, laptop / "tls" / "gcs-laptop")):
        dst.with_suffix(".pem").write_bytes(src.certificate.read_bytes())
        dst.with_suffix(".key").write_bytes(src.private_key.read_bytes())
        dst.with_suffix(".key").chmod(0o600)
    for key_path in (pi / "ground-keys" / "gcs-laptop.key", laptop / "gcs-laptop.key"):
        key_path.write_bytes(KEY_BYTES + b"\n")
        key_path.chmod(0o600)
    onboard = tmp / "onboard.toml"
    onboard.write_text((EXAMPLES / "onboard.toml").read_text().replace("/etc/spero-onboard/", f"{pi}/"))
    gcs = tmp / "gcs-laptop.toml"
    gcs.write_text((EXAMPLES / "gcs-laptop.toml").read_text().replace("~/.config/spero-onboard/", f"{laptop}/"))
    return onboard, gcs
