"""Trainers' tokens: JWTs signed with the fleet's Ed25519 key (RFC 8037, ``EdDSA``).

``ling token issue`` signs one with the private key, which only the operator holds; every service
verifies with the public key (``LING_TOKEN_PUBLIC_KEY``). A token names the trainer (``sub``), the
fleet and the role, and expires; nothing in a request can change what it says.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import jwt
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from ling.errors import InvalidArgument, Unauthenticated
from ling.limits import check_id, check_name
from ling.security.pki import write_file
from ling.security.principal import Kind, Principal

ISSUER = "ling"
AUDIENCE = "ling-fleet"
ALGORITHM = "EdDSA"
ROLES = ("trainer", "admin")
DEFAULT_TTL = datetime.timedelta(days=30)
#: File names of the fleet's signing key pair in a PKI directory.
PRIVATE_KEY = "token.key"
PUBLIC_KEY = "token.pub"


def ensure_signing_key(directory: Path) -> Path:
    """The fleet's signing key pair in ``directory``, made once; the public key's path."""
    private, public = directory / PRIVATE_KEY, directory / PUBLIC_KEY
    if not private.exists():
        directory.mkdir(parents=True, exist_ok=True)
        key = Ed25519PrivateKey.generate()
        pem = key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
        write_file(private, pem, private=True)
        public.unlink(missing_ok=True)
    if not public.exists():
        key = _private_key(private)
        pem = key.public_key().public_bytes(
            serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
        )
        write_file(public, pem, private=False)
    return public


def _private_key(path: Path) -> Ed25519PrivateKey:
    key = serialization.load_pem_private_key(path.read_bytes(), None)
    if not isinstance(key, Ed25519PrivateKey):
        raise ValueError(f"{path} is not an Ed25519 private key")
    return key


def issue_token(
    private_key: Path,
    trainer: str,
    fleet: str,
    role: str = "trainer",
    ttl: datetime.timedelta = DEFAULT_TTL,
) -> str:
    """A token for ``trainer`` of ``fleet``, signed with the key at ``private_key``."""
    check_name("trainer", trainer, required=True)
    check_id(fleet, "fleet")
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    now = datetime.datetime.now(datetime.UTC)
    claims = {
        "iss": ISSUER,
        "aud": AUDIENCE,
        "sub": trainer,
        "fleet": fleet,
        "role": role,
        "iat": now,
        "exp": now + ttl,
    }
    return jwt.encode(claims, _private_key(private_key), algorithm=ALGORITHM)


class TokenVerifier:
    """Checks tokens against the fleet's public key; the trainer they name."""

    def __init__(self, public_key: Path) -> None:
        key = serialization.load_pem_public_key(public_key.read_bytes())
        if not isinstance(key, Ed25519PublicKey):
            raise ValueError(f"{public_key} is not an Ed25519 public key")
        self._key = key

    def verify(self, token: str) -> Principal:
        """The trainer of a valid token; Unauthenticated says why another is not."""
        try:
            claims = jwt.decode(
                token,
                self._key,
                algorithms=[ALGORITHM],
                audience=AUDIENCE,
                issuer=ISSUER,
                options={"require": ["exp", "sub", "iss", "aud"]},
            )
        except jwt.ExpiredSignatureError:
            raise Unauthenticated("the token has expired: ask for a new one") from None
        except jwt.InvalidTokenError as exc:
            raise Unauthenticated(f"the token is not valid: {exc}") from None
        role, fleet, trainer = claims.get("role", "trainer"), claims.get("fleet"), claims["sub"]
        if role not in ROLES or not isinstance(fleet, str) or not isinstance(trainer, str):
            raise Unauthenticated("the token names no fleet or trainer, or an unknown role")
        try:
            check_name("trainer", trainer, required=True)
            check_id(fleet, "fleet")
        except InvalidArgument as exc:
            raise Unauthenticated(f"the token's {exc}") from None
        return Principal(Kind.TRAINER, trainer, fleet, admin=role == "admin")
