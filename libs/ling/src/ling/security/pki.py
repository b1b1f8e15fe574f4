"""The fleet's certificates: a certificate authority, and one certificate per identity.

Every process of the fleet proves who it is with a certificate of the fleet's CA, on gRPC (mutual
TLS) and on the bus (Zenoh over TLS, mutual): a service's certificate names the service
(``knowledge``), a robot's the adapter and the robot (``robot-adapter/kuri-1``), the router's
``router``, an operator's machine ``operator/<name>``. The name is the certificate's common name,
which is what Zenoh's access control matches, and a DNS name among its subject alternative names.

``ensure`` makes what a development fleet needs on first run (``ling up``, the demo, the tests):
the CA, then each missing, expiring or foreign certificate; ``issue`` one more; ``rotate`` all
leaves anew (the CA too when asked). Production mounts certificates of its own CA instead
(docs/security.md: cert-manager on Kubernetes). Keys are ECDSA P-256 in PKCS#8, written 0600.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from ling.security.principal import SERVICES

#: The names every fleet's certificates use besides its services' (``principal.SERVICES``).
ROUTER = "router"
OPERATOR = "operator"  # a trainer's or an operator's machine: `ling`, the demo, scripts
ROBOT = "robot-adapter"


def robot_identity(robot_id: str) -> str:
    """The certificate name of a robot: ``robot-adapter/<id>``."""
    return f"{ROBOT}/{robot_id}"


#: The names that serve: the services' gRPC, the router, and Redis (TLS with a certificate of
#: the fleet's CA, docs/deploy.md). Every other certificate (a robot, an operator's machine,
#: any name made by hand) is good as a client alone.
REDIS = "redis"
SERVERS = SERVICES | {ROUTER, REDIS}


def serves(name: str) -> bool:
    """Whether ``name`` serves, so that its certificate may be a server's; nobody else can pose
    as one."""
    return name in SERVERS


#: Where a development fleet keeps its CA, certificates and token key (relative to the cwd).
DEFAULT_DIR = Path("var/pki")
#: The hosts a development certificate is valid for: the fleet runs on loopback.
LOOPBACK = ("localhost", "127.0.0.1", "::1")
CA_DAYS = 3650
LEAF_DAYS = 365
#: A certificate that expires sooner than this is issued anew by ``ensure``.
RENEW_BEFORE = datetime.timedelta(days=30)
ORGANIZATION = "LING fleet"


@dataclass(frozen=True)
class Credentials:
    """The files of one identity: the CA to trust, its certificate and its private key."""

    ca: Path
    cert: Path
    key: Path

    def read(self) -> tuple[bytes, bytes, bytes]:
        """CA, certificate and key, as PEM; OSError naming the file that cannot be read."""
        return self.ca.read_bytes(), self.cert.read_bytes(), self.key.read_bytes()


def credentials(directory: Path, name: str) -> Credentials:
    """Where ``name``'s files lie in ``directory`` (``robot-adapter/kuri-1`` in a subfolder)."""
    return Credentials(directory / "ca.crt", directory / f"{name}.crt", directory / f"{name}.key")


def common_name(certificate: x509.Certificate) -> str:
    names = certificate.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else ""


def write_file(path: Path, data: bytes, private: bool) -> None:
    """Write atomically; a private key is never readable by others, not even for a moment."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.unlink(missing_ok=True)  # a leftover keeps its mode: make the file anew
    fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as out:
        out.write(data)
    os.replace(partial, path)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _subject(name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, ORGANIZATION),
            x509.NameAttribute(NameOID.COMMON_NAME, name),
        ]
    )


def _san(name: str, hosts: Iterable[str]) -> x509.SubjectAlternativeName:
    entries: list[x509.GeneralName] = [x509.DNSName(name.replace("/", "."))]
    for host in hosts:
        try:
            entries.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            entries.append(x509.DNSName(host))
    return x509.SubjectAlternativeName(entries)


@dataclass(frozen=True)
class Authority:
    """The CA's certificate and key, which sign every other certificate."""

    certificate: x509.Certificate
    key: ec.EllipticCurvePrivateKey

    @classmethod
    def create(cls, name: str = "LING fleet development CA") -> Authority:
        key = ec.generate_private_key(ec.SECP256R1())
        now = datetime.datetime.now(datetime.UTC)
        certificate = (
            x509.CertificateBuilder()
            .subject_name(_subject(name))
            .issuer_name(_subject(name))
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=CA_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(
                x509.KeyUsage(
                    digital_signature=True,
                    key_cert_sign=True,
                    crl_sign=True,
                    content_commitment=False,
                    key_encipherment=False,
                    data_encipherment=False,
                    key_agreement=False,
                    encipher_only=False,
                    decipher_only=False,
                ),
                critical=True,
            )
            .add_extension(
                x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False
            )
            .sign(key, hashes.SHA256())
        )
        return cls(certificate, key)

    @classmethod
    def load(cls, directory: Path) -> Authority:
        certificate = x509.load_pem_x509_certificate((directory / "ca.crt").read_bytes())
        key = serialization.load_pem_private_key((directory / "ca.key").read_bytes(), None)
        if not isinstance(key, ec.EllipticCurvePrivateKey):
            raise ValueError(f"{directory / 'ca.key'} is not an EC key")
        return cls(certificate, key)

    def save(self, directory: Path) -> None:
        write_file(directory / "ca.key", _key_pem(self.key), private=True)
        write_file(
            directory / "ca.crt", self.certificate.public_bytes(serialization.Encoding.PEM), False
        )

    def issue(
        self, name: str, hosts: Sequence[str] = LOOPBACK, days: int = LEAF_DAYS
    ) -> tuple[bytes, bytes]:
        """A certificate for ``name``: (certificate, key) PEM. One that ``serves`` is good as
        server (for ``hosts``) and as client; any other as client alone."""
        usages = [ExtendedKeyUsageOID.CLIENT_AUTH]
        if serves(name):
            usages.insert(0, ExtendedKeyUsageOID.SERVER_AUTH)
        else:
            hosts = ()
        key = ec.generate_private_key(ec.SECP256R1())
        now = datetime.datetime.now(datetime.UTC)
        certificate = (
            x509.CertificateBuilder()
            .subject_name(_subject(name))
            .issuer_name(self.certificate.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_san(name, hosts), critical=False)
            .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_public_key(self.key.public_key()),
                critical=False,
            )
            .sign(self.key, hashes.SHA256())
        )
        return certificate.public_bytes(serialization.Encoding.PEM), _key_pem(key)

    def signed(self, certificate: x509.Certificate) -> bool:
        """Whether ``certificate`` was issued by this CA (its signature checks out)."""
        try:
            certificate.verify_directly_issued_by(self.certificate)
        except (InvalidSignature, ValueError, TypeError):
            return False
        return True


def issue(
    directory: Path, name: str, hosts: Sequence[str] = LOOPBACK, days: int = LEAF_DAYS
) -> Credentials:
    """Issue ``name``'s certificate with the CA in ``directory``, replacing any former one."""
    authority = Authority.load(directory)
    cert, key = authority.issue(name, hosts, days)
    found = credentials(directory, name)
    write_file(found.key, key, private=True)
    write_file(found.cert, cert, private=False)
    return found


def _current(authority: Authority, path: Path) -> bool:
    """The certificate at ``path`` exists, is the CA's, and does not expire soon."""
    try:
        certificate = x509.load_pem_x509_certificate(path.read_bytes())
    except (OSError, ValueError):
        return False
    left = certificate.not_valid_after_utc - datetime.datetime.now(datetime.UTC)
    return left > RENEW_BEFORE and authority.signed(certificate)


def ensure(directory: Path, names: Iterable[str], hosts: Sequence[str] = LOOPBACK) -> list[str]:
    """A development PKI in ``directory``: the CA (made once), then a certificate for every
    name that has none, one of another CA, or one that expires within ``RENEW_BEFORE``. The
    names issued now."""
    if (directory / "ca.crt").exists():
        authority = Authority.load(directory)
    else:
        authority = Authority.create()
        authority.save(directory)
    issued = []
    for name in names:
        if not _current(authority, credentials(directory, name).cert):
            issue(directory, name, hosts)
            issued.append(name)
    return issued


def leaves(directory: Path) -> list[str]:
    """The names that have a certificate in ``directory``."""
    found = []
    for path in sorted(directory.rglob("*.crt")):
        if path.name != "ca.crt":
            found.append(path.relative_to(directory).with_suffix("").as_posix())
    return found


def hosts_of(certificate: x509.Certificate) -> list[str]:
    """The hosts a certificate serves on: its subject alternative names but its own name's."""
    own = common_name(certificate).replace("/", ".")
    try:
        names = certificate.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:  # made elsewhere, without any: it serves nowhere
        return []
    found = [str(ip) for ip in names.get_values_for_type(x509.IPAddress)]
    return [n for n in names.get_values_for_type(x509.DNSName) if n != own] + found


def rotate(directory: Path, new_ca: bool = False) -> list[str]:
    """Issue every certificate in ``directory`` anew, for the hosts it served on (with a new CA
    when ``new_ca``: every process then needs its new files before it reconnects); the names
    issued."""
    names = leaves(directory)
    served = {
        name: hosts_of(
            x509.load_pem_x509_certificate(credentials(directory, name).cert.read_bytes())
        )
        for name in names
    }
    if new_ca:
        Authority.create().save(directory)
    for name in names:
        issue(directory, name, served[name])
    return names
