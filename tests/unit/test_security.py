"""The security core without a network: certificates, tokens and who may act for whom."""

from __future__ import annotations

import datetime
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from cryptography.x509.oid import ExtendedKeyUsageOID

from ling.errors import PermissionDenied, Unauthenticated
from ling.security import pki, principal, tokens
from ling.security.principal import Kind, Principal, on_behalf, sees
from ling.security.transport import bearer


def test_ensure_makes_a_ca_and_each_certificate_once(tmp_path: Path) -> None:
    names = ["knowledge", "robot-adapter/kuri-1"]
    assert pki.ensure(tmp_path, names) == names
    assert pki.ensure(tmp_path, names) == []  # all current: nothing issued again
    assert pki.leaves(tmp_path) == sorted(names)
    robot = x509.load_pem_x509_certificate((tmp_path / "robot-adapter/kuri-1.crt").read_bytes())
    assert pki.common_name(robot) == "robot-adapter/kuri-1"
    dns = robot.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "robot-adapter.kuri-1" in dns.get_values_for_type(x509.DNSName)
    for key in (tmp_path / "ca.key", tmp_path / "robot-adapter/kuri-1.key"):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600  # the owner's alone


def test_a_certificate_of_another_ca_is_issued_anew(tmp_path: Path) -> None:
    pki.ensure(tmp_path / "a", ["learner"])
    pki.ensure(tmp_path / "b", ["learner"])
    (tmp_path / "a" / "learner.crt").write_bytes((tmp_path / "b" / "learner.crt").read_bytes())
    assert pki.ensure(tmp_path / "a", ["learner"]) == ["learner"]


def test_rotation_reissues_every_certificate(tmp_path: Path) -> None:
    pki.ensure(tmp_path, ["translator", "router"])
    before = (tmp_path / "router.crt").read_bytes()
    old_ca = (tmp_path / "ca.crt").read_bytes()
    assert pki.rotate(tmp_path, new_ca=True) == ["router", "translator"]
    assert (tmp_path / "router.crt").read_bytes() != before
    authority = pki.Authority.load(tmp_path)
    assert authority.certificate.public_bytes(Encoding.PEM) != old_ca
    certificate = x509.load_pem_x509_certificate((tmp_path / "router.crt").read_bytes())
    assert authority.signed(certificate)


def test_a_token_says_who_and_cannot_be_forged_or_outlive_itself(tmp_path: Path) -> None:
    tokens.ensure_signing_key(tmp_path / "ours")
    tokens.ensure_signing_key(tmp_path / "theirs")
    verifier = tokens.TokenVerifier(tmp_path / "ours" / tokens.PUBLIC_KEY)
    key = tmp_path / "ours" / tokens.PRIVATE_KEY
    alice = verifier.verify(tokens.issue_token(key, "alice", "home", "admin"))
    assert alice == Principal(Kind.TRAINER, "alice", "home", admin=True)
    forged = tokens.issue_token(tmp_path / "theirs" / tokens.PRIVATE_KEY, "alice", "home")
    with pytest.raises(Unauthenticated, match="not valid"):
        verifier.verify(forged)
    expired = tokens.issue_token(key, "alice", "home", ttl=-datetime.timedelta(seconds=1))
    with pytest.raises(Unauthenticated, match="expired"):
        verifier.verify(expired)
    with pytest.raises(Unauthenticated):
        verifier.verify("not.a.token")
    with pytest.raises(ValueError, match="role"):
        tokens.issue_token(key, "alice", "home", "root")


def test_bearer_reads_the_authorization_metadata() -> None:
    assert bearer([("user-agent", "x"), ("authorization", "Bearer abc")]) == "abc"
    assert bearer([("user-agent", "x")]) is None
    with pytest.raises(Unauthenticated):
        bearer([("authorization", "Basic abc")])


ALICE = Principal(Kind.TRAINER, "alice", "home")
ROOT = Principal(Kind.TRAINER, "root", "home", admin=True)
EVE = Principal(Kind.TRAINER, "eve", "lab", admin=True)
LEARNER = Principal(Kind.SERVICE, "learner")


def acting(caller: Principal | None, trainer: str, fleet: str) -> tuple[str, str]:
    principal.bind(caller)
    try:
        return on_behalf(trainer, fleet, "do it")
    finally:
        principal.bind(None)


def test_a_trainer_acts_only_as_themself_an_admin_for_their_fleet() -> None:
    assert acting(ALICE, "", "") == ("alice", "home")  # empty fields: the token's
    assert acting(ALICE, "alice", "home") == ("alice", "home")
    with pytest.raises(PermissionDenied, match="trainer alice"):
        acting(ALICE, "bob", "")
    with pytest.raises(PermissionDenied):
        acting(ALICE, "", "lab")
    assert acting(ROOT, "bob", "") == ("bob", "home")
    with pytest.raises(PermissionDenied):
        acting(EVE, "bob", "home")  # an admin of another fleet
    assert acting(LEARNER, "bob", "lab") == ("bob", "lab")  # a service acts for whom it names
    assert acting(None, "bob", "home") == ("bob", "home")  # an insecure fleet


def test_what_a_trainer_sees() -> None:
    assert sees(ALICE, "alice", "home", shared=False)
    assert not sees(ALICE, "bob", "home", shared=False)
    assert sees(ALICE, "bob", "home", shared=True)
    assert not sees(ALICE, "bob", "lab", shared=True)
    assert sees(ROOT, "bob", "home", shared=False)
    assert sees(LEARNER, "bob", "lab", shared=False) and sees(None, "bob", "lab", False)


def test_a_machine_certificate_is_a_client_alone_and_rotation_keeps_hosts(tmp_path: Path) -> None:
    pki.ensure(tmp_path, ["operator", "robot-adapter/kuri-1", "knowledge"])

    def load(name: str) -> x509.Certificate:
        return x509.load_pem_x509_certificate((tmp_path / f"{name}.crt").read_bytes())

    def usages(name: str) -> list[x509.ObjectIdentifier]:
        return list(load(name).extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)

    for machine in ("operator", "robot-adapter/kuri-1"):
        assert usages(machine) == [ExtendedKeyUsageOID.CLIENT_AUTH]
        assert pki.hosts_of(load(machine)) == []
    assert ExtendedKeyUsageOID.SERVER_AUTH in usages("knowledge")
    pki.issue(tmp_path, "router", ("zenohd", *pki.LOOPBACK))
    pki.rotate(tmp_path)
    assert pki.hosts_of(load("router")) == ["zenohd", "localhost", "127.0.0.1", "::1"]
