"""Typed settings from ``LING_*`` environment variables: one base, one subclass per service.

A field's variable is its name upper-cased after ``LING_`` (``grpc_address`` is
``LING_GRPC_ADDRESS``); the bus is the nested ``zenoh`` model (``LING_ZENOH_MODE``, ...). Empty
variables count as unset. Reading settings only reads: the environment and, for a
``LING_ZENOH_CONFIG``, that file. ``variables`` describes every setting for ``--help``, the
docs' tables (``ling.settings.docs``) and the deployment test, so that all say the same.
"""

from __future__ import annotations

import os
import re
import socket
from abc import abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, TypeVar, get_args, get_origin

import annotated_types
import zenoh
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
)
from pydantic.fields import FieldInfo
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict
from pydantic_settings import SettingsError as SourceError

from ling.errors import InvalidArgument
from ling.limits import (
    GRPC_QUEUE,
    GRPC_STREAMS,
    GRPC_STREAMS_PER_CALLER,
    GRPC_WORKERS,
    HEALTH_INTERVAL_S,
    HEALTH_TIMEOUT_S,
    ID_FORBIDDEN,
    MAX_GRPC_CALLS,
    MAX_HEALTH_S,
    MAX_NAME,
    REDIS_TIMEOUT_S,
    check_id,
)
from ling.security import pki, tokens

PREFIX = "LING_"
REDIS_SCHEMES = ("redis://", "rediss://", "unix://")
S = TypeVar("S", bound="Settings")


def allowed(text: str) -> dict[str, Any]:
    """``json_schema_extra`` for a field whose allowed values no type or bound says."""
    return {"allowed": text}


def _endpoints(value: object) -> object:
    if isinstance(value, str):
        return tuple(e.strip() for e in value.split(",") if e.strip())
    return value


def zenoh_reason(exc: zenoh.ZError) -> str:
    """Zenoh's message without the Rust source locations it carries."""
    reason = re.sub(r" at \S+\.rs:\d+\.?", "", str(exc)).strip()
    return re.sub(r'^Str\("(.*)"\)$', r"\1", reason)


def parse_overrides(text: str) -> tuple[tuple[str, str], ...]:
    """``key/path=json5value`` pairs separated by ``;``, each checked against Zenoh's schema."""
    pairs: list[tuple[str, str]] = []
    for item in (i.strip() for i in text.split(";")):
        if not item:
            continue
        key, equals, value = item.partition("=")
        if not equals or not key.strip() or not value.strip():
            raise ValueError(f"{item!r} is not key/path=json5value")
        pairs.append((key.strip(), value.strip()))
    probe = zenoh.Config()
    for key, value in pairs:
        try:
            probe.insert_json5(key, value)
        except zenoh.ZError as exc:
            raise ValueError(f"{key}={value}: {zenoh_reason(exc)}") from None
    return tuple(pairs)


Endpoints = Annotated[
    tuple[str, ...],
    NoDecode,
    Field(json_schema_extra=allowed("Zenoh endpoints: tls/host:port (tcp/ when insecure)")),
]


class BusConfig(BaseModel):
    """How a service joins the bus (``LING_ZENOH_*``; ``ling.bus.zenoh_config`` merges them).

    A config file replaces the defaults (peer, multicast scouting off); the overrides apply on
    top of it; then mode, listen and connect, where they are set.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["peer", "client", "router"] = Field(
        default="peer", description="how the session joins the bus"
    )
    listen: Endpoints = Field(default=(), description="endpoints to listen on, comma-separated")
    connect: Endpoints = Field(default=(), description="endpoints to connect to, comma-separated")
    config: Path | None = Field(
        default=None,
        description="a full Zenoh JSON5 config file, in place of the defaults",
        json_schema_extra=allowed("a readable Zenoh config file"),
    )
    config_override: Annotated[tuple[tuple[str, str], ...], NoDecode] = Field(
        default=(),
        description="Zenoh settings applied on top, like rmw_zenoh's ZENOH_CONFIG_OVERRIDE",
        json_schema_extra=allowed("key/path=json5value pairs separated by ;"),
    )

    _split = field_validator("listen", "connect", mode="before")(_endpoints)

    @field_validator("config")
    @classmethod
    def _readable(cls, path: Path | None) -> Path | None:
        if path is not None:
            try:
                zenoh.Config.from_file(path)
            except zenoh.ZError as exc:
                raise ValueError(f"not a Zenoh config file: {zenoh_reason(exc)}") from None
        return path

    @field_validator("config_override", mode="before")
    @classmethod
    def _pairs(cls, value: object) -> object:
        return parse_overrides(value) if isinstance(value, str) else value

    @classmethod
    def from_env(cls) -> BusConfig:
        """The bus settings alone, for tools that join the bus without being a service."""
        return load(Settings).zenoh


class Settings(BaseSettings):
    """What every process of the fleet reads: the bus."""

    model_config = SettingsConfigDict(
        env_prefix=PREFIX,
        env_nested_delimiter="_",
        env_nested_max_split=1,
        env_ignore_empty=True,
        extra="forbid",
        frozen=True,
    )

    zenoh: BusConfig = BusConfig()


def _upper(value: object) -> object:
    return value.upper() if isinstance(value, str) else value


class SecureSettings(Settings):
    """A process of the fleet with credentials: the CA it trusts, its certificate and key."""

    insecure: bool = Field(
        default=False,
        description="DEVELOPMENT ONLY: plaintext gRPC and Zenoh, and no caller is authenticated",
    )
    pki_dir: Path = Field(
        default=pki.DEFAULT_DIR,
        description="folder of the fleet's CA and certificates (ling certs init makes one)",
    )
    tls_ca: Path | None = Field(
        default=None, description="the CA that every peer's certificate must be signed by"
    )
    tls_cert: Path | None = Field(
        default=None, description="this process's certificate; unset: <pki_dir>/<identity>.crt"
    )
    tls_key: Path | None = Field(
        default=None, description="its private key; unset: <pki_dir>/<identity>.key"
    )

    @property
    @abstractmethod
    def identity(self) -> str:
        """The common name of this process's certificate: the name access control knows (each
        kind of process says its own)."""

    @property
    def credentials(self) -> pki.Credentials | None:
        """The CA, certificate and key this process uses; None when it runs insecure."""
        if self.insecure:
            return None
        found = pki.credentials(self.pki_dir, self.identity)
        return pki.Credentials(
            self.tls_ca or found.ca, self.tls_cert or found.cert, self.tls_key or found.key
        )


def _address(address: str) -> str:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError("must be host:port")
    return address


#: A gRPC address, host:port.
Address = Annotated[str, AfterValidator(_address), Field(json_schema_extra=allowed("host:port"))]


def _metrics_address(address: str | None) -> str | None:
    if address is None or address.strip().lower() == "off":
        return None
    return _address(address)


#: Where metrics are served over HTTP, host:port; ``off`` (None) for nowhere.
MetricsAddress = Annotated[
    str | None,
    AfterValidator(_metrics_address),
    Field(json_schema_extra=allowed("host:port (port 0: any free one), or off")),
]


class ServiceSettings(SecureSettings):
    """The base of a service's settings: its name, logging, its credentials and the bus."""

    #: The service's name: in logs, its liveliness token and its messages.
    SERVICE: ClassVar[str] = "service"

    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"] = Field(
        default="INFO", description="logging level"
    )
    log_format: Literal["text", "json"] = Field(
        default="text", description="log lines: text, or one JSON object per line"
    )
    metrics_address: MetricsAddress = Field(
        default="127.0.0.1:0",
        description="where Prometheus reads the service's metrics over HTTP (/metrics); port 0:"
        " any free one, which the log says; off: none (the bus still answers ling status)",
    )
    health_interval: float = Field(
        default=HEALTH_INTERVAL_S,
        gt=0,
        le=MAX_HEALTH_S,
        description="seconds between two rounds of the service's health checks (bus, store...)",
    )
    health_timeout: float = Field(
        default=HEALTH_TIMEOUT_S,
        gt=0,
        le=MAX_HEALTH_S,
        description="seconds one health check may take before it counts as failed",
    )

    _level = field_validator("log_level", mode="before")(_upper)

    @property
    def instance(self) -> str:
        """This process's name on the bus (its liveliness token)."""
        return f"{socket.gethostname()}-{os.getpid()}"

    @property
    def log_fields(self) -> dict[str, str]:
        """Fields every log line of the process carries besides ``service``."""
        return {}

    @property
    def identity(self) -> str:
        return self.SERVICE


class GrpcServiceSettings(ServiceSettings):
    """A service that serves gRPC (with health and reflection) besides joining the bus."""

    #: Each service sets its own default port; a subclass without one needs LING_GRPC_ADDRESS.
    grpc_address: Address = Field(description="where gRPC listens")
    grpc_reflection: bool = Field(
        default=False, description="serve gRPC reflection (lists every method to any caller)"
    )
    grpc_workers: int = Field(
        default=GRPC_WORKERS, ge=1, le=MAX_GRPC_CALLS, description="unary gRPC calls run at once"
    )
    grpc_streams: int = Field(
        default=GRPC_STREAMS,
        ge=0,
        le=MAX_GRPC_CALLS,
        description="gRPC streams held open at once, on workers besides the unary calls'",
    )
    grpc_streams_per_caller: int = Field(
        default=GRPC_STREAMS_PER_CALLER,
        ge=1,
        le=MAX_GRPC_CALLS,
        description="gRPC streams one caller may hold open at once",
    )
    grpc_queue: int = Field(
        default=GRPC_QUEUE,
        ge=0,
        le=MAX_GRPC_CALLS,
        description="gRPC calls that may wait for a worker; more are refused RESOURCE_EXHAUSTED",
    )
    token_public_key: Path | None = Field(
        default=None,
        description="the fleet's key that trainers' tokens are checked with; unset: "
        "<pki_dir>/token.pub",
    )

    @property
    def token_key(self) -> Path:
        return self.token_public_key or self.pki_dir / tokens.PUBLIC_KEY


def _redis_url(url: str | None) -> str | None:
    if url is not None and not url.startswith(REDIS_SCHEMES):
        raise ValueError(f"must start with {', '.join(REDIS_SCHEMES)}")
    return url


#: A Redis URL, or None (unset): the service's embedded SQLite store.
RedisUrl = Annotated[
    str | None,
    AfterValidator(_redis_url),
    Field(json_schema_extra=allowed(f"a URL starting {', '.join(REDIS_SCHEMES)}")),
]
#: The password of a URL: ``scheme://user:password@`` (the password runs to the last ``@``).
_PASSWORD = re.compile(r"(?P<start>[A-Za-z][A-Za-z0-9+.-]*://[^:/?#@\s]*):[^/?#\s]*@")


def redacted(text: str) -> str:
    """``text`` with the password of every URL in it shown as ``***``: what a log line, an
    error or --help may say of ``redis://knowledge:secret@redis:6379/0``."""
    return _PASSWORD.sub(r"\g<start>:***@", text)


@dataclass(frozen=True)
class RedisTarget:
    """A Redis to connect to: its URL (user and password in it, ``rediss://`` for TLS), the
    TLS files: the CA that the server's certificate must be signed by (unset: the system's), and
    the certificate and key this process presents (for a server that asks for one), and whether
    it is a node of a Redis Cluster (``ling.storage.redis_client``)."""

    url: str
    ca: Path | None = None
    cert: Path | None = None
    key: Path | None = None
    cluster: bool = False

    @property
    def where(self) -> str:
        """The URL without its password."""
        return redacted(self.url)

    def options(self) -> dict[str, str | float]:
        """The keyword arguments of ``redis.Redis.from_url``: the TLS files, and timeouts so
        that a Redis that vanished without closing its connection is an error, not a hang."""
        files = {"ssl_ca_certs": self.ca, "ssl_certfile": self.cert, "ssl_keyfile": self.key}
        return {
            "socket_timeout": REDIS_TIMEOUT_S,
            "socket_connect_timeout": REDIS_TIMEOUT_S,
            **{name: str(path) for name, path in files.items() if path is not None},
        }


_TLS_FILE = allowed("a readable PEM file, with a rediss:// LING_REDIS_URL")


class RedisSettings(GrpcServiceSettings):
    """A service that keeps its state in Redis when LING_REDIS_URL is set, else in SQLite."""

    # repr=False: the URL may carry a password, and a repr of the settings must not show it
    redis_url: RedisUrl = Field(
        default=None,
        repr=False,
        description="Redis for the service's state, redis://[user:password@]host:port/db "
        "(rediss:// for TLS); SQLite when unset",
    )
    redis_ca: Path | None = Field(
        default=None,
        description="CA file that Redis's certificate must be signed by; unset: the system's CAs",
        json_schema_extra=_TLS_FILE,
    )
    redis_cert: Path | None = Field(
        default=None,
        description="certificate presented to Redis; its key in LING_REDIS_KEY, or in the same "
        "file",
        json_schema_extra=_TLS_FILE,
    )
    redis_key: Path | None = Field(
        default=None, description="its private key", json_schema_extra=_TLS_FILE
    )
    redis_cluster: bool = Field(
        default=False,
        description="LING_REDIS_URL is a node of a Redis Cluster: the client finds the others "
        "and follows the slots as they move",
    )

    @field_validator("redis_ca", "redis_cert", "redis_key")
    @classmethod
    def _tls_file(cls, path: Path | None, info: ValidationInfo) -> Path | None:
        if path is None:
            return None
        if not str(info.data.get("redis_url") or "").startswith("rediss://"):
            raise ValueError("is for TLS: LING_REDIS_URL must start with rediss://")
        if not path.is_file():
            raise ValueError("is not a readable file")
        if info.field_name == "redis_key" and info.data.get("redis_cert") is None:
            raise ValueError("needs LING_REDIS_CERT, the certificate it goes with")
        return path

    @property
    def redis(self) -> RedisTarget | None:
        """Where the state is kept in Redis; None: in SQLite."""
        if self.redis_url is None:
            return None
        return RedisTarget(
            self.redis_url, self.redis_ca, self.redis_cert, self.redis_key, self.redis_cluster
        )


def _identifier(value: str) -> str:
    """``ling.limits.check_id``, its reason said as a setting's (the variable names the field)."""
    try:
        return check_id(value)
    except InvalidArgument as exc:
        raise ValueError(exc.description) from None


#: An id of a robot or a fleet.
Identifier = Annotated[
    str,
    AfterValidator(_identifier),
    Field(
        json_schema_extra=allowed(f"an id: {MAX_NAME} characters at most, none of {ID_FORBIDDEN}")
    ),
]


# --- describing settings ----------------------------------------------------------------------


@dataclass(frozen=True)
class Variable:
    """One environment variable of a settings model, as --help and the docs show it."""

    name: str
    meaning: str
    default: str
    allowed: str


def _show(value: object) -> str:
    if value is None:
        return "unset"
    if isinstance(value, tuple):
        return ", ".join(str(v) for v in value) or "none"
    return str(value)


_KINDS: dict[type, str] = {int: "an integer", float: "a number", Path: "a path"}


def _allowed(field: FieldInfo) -> str:
    extra = field.json_schema_extra
    if isinstance(extra, dict) and "allowed" in extra:
        return str(extra["allowed"])
    annotation = field.annotation
    if get_origin(annotation) is Literal:
        return " | ".join(str(a) for a in get_args(annotation))
    bounds: dict[str, object] = {}
    for item in field.metadata:
        for name in ("ge", "gt", "le", "lt"):
            if isinstance(item, getattr(annotated_types, name.title())):
                bounds[name] = getattr(item, name)
    kind = _KINDS.get(annotation, "text") if isinstance(annotation, type) else "text"
    low = f">= {bounds['ge']}" if "ge" in bounds else f"> {bounds['gt']}" if "gt" in bounds else ""
    high = f"<= {bounds['le']}" if "le" in bounds else f"< {bounds['lt']}" if "lt" in bounds else ""
    if "ge" in bounds and "le" in bounds:
        return f"{kind}, {bounds['ge']} to {bounds['le']}"
    return ", ".join(p for p in (kind, low, high) if p)


def _variable(name: str, field: FieldInfo) -> Variable:
    return Variable(name, field.description or "", _show(field.default), _allowed(field))


def variables(model: type[Settings]) -> list[Variable]:
    """Every variable of ``model``: its own first, then the shared ones, the bus last."""
    shared = set(GrpcServiceSettings.model_fields)
    fields = sorted(model.model_fields.items(), key=lambda item: item[0] in shared)
    found: list[Variable] = []
    for name, field in fields:
        if name == "zenoh":
            continue
        found.append(_variable(PREFIX + name.upper(), field))
    for name, field in BusConfig.model_fields.items():
        found.append(_variable(f"{PREFIX}ZENOH_{name.upper()}", field))
    return found


def table(model: type[Settings]) -> str:
    """The markdown table of ``model``'s variables."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = ["| variable | meaning | default | allowed |", "|---|---|---|---|"]
    lines += [
        f"| `{v.name}` | {cell(v.meaning)} | `{cell(v.default)}` | {cell(v.allowed)} |"
        for v in variables(model)
    ]
    return "\n".join(lines)


def help_text(model: type[Settings], doc: str) -> str:
    """``--help``: the program's docstring, then its settings."""
    return f"{doc.strip()}\n\nSettings (environment variables):\n\n{table(model)}\n"


# --- reading ----------------------------------------------------------------------------------


class SettingsError(ValueError):
    """A setting has a value it may not have; the message names the variable, on one line."""


def _describe(model: type[Settings], error: Any) -> str:
    loc = [str(part) for part in error["loc"]]
    nested = bool(loc) and loc[0] == "zenoh" and len(loc) > 1
    path = loc[:2] if nested else loc[:1]
    name = PREFIX + "_".join(path).upper()
    field = (BusConfig.model_fields if nested else model.model_fields).get(path[-1] if path else "")
    if error["type"] == "extra_forbidden":  # a misspelt LING_ZENOH_ variable, most likely
        if not nested:
            return f"{name} is not a setting"
        bus = ", ".join(f"{PREFIX}ZENOH_{n.upper()}" for n in BusConfig.model_fields)
        return f"{name} is not a setting; the bus's are {bus}"
    reason = str(error["msg"]).removeprefix("Value error, ")
    text = f"{name}={error['input']!r}: {reason}"
    if field is not None:
        text += f" (allowed: {_allowed(field)})"
    return redacted(" ".join(text.split()))


def load(model: type[S]) -> S:
    """``model`` read from the environment; SettingsError names what is wrong."""
    try:
        return model()
    except ValidationError as exc:
        raise SettingsError("; ".join(_describe(model, e) for e in exc.errors())) from None
    except SourceError as exc:  # a value meant as JSON that is not
        field = re.search(r'field "(\w+)"', str(exc))
        name = PREFIX + field.group(1).upper() if field else "a LING_ variable"
        raise SettingsError(redacted(f"{name}: {exc.__cause__ or exc}")) from None


#: A store's Redis key prefix: its keys are ``{prefix}:...``, a Redis Cluster hash tag, which
#: braces would break and an empty prefix would not be.
RedisPrefix = Annotated[
    str,
    Field(pattern=r"^[A-Za-z0-9_.:-]+$", json_schema_extra=allowed("letters, digits and _ . : -")),
]
