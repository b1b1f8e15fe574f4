"""The router's access control: what each identity of the fleet may say and hear on the bus.

Every session reaches the others through the router over mutual TLS (``ling.bus``), so the
router knows a session by the common name of its certificate, and Zenoh's access control
(``access_control`` in the router's config, rules by ``cert_common_names``) lets through only
what that identity's part in the fleet needs; everything else is dropped (default deny), and a
session whose certificate the roster does not name may do nothing at all:

- a robot ``robot-adapter/<id>`` publishes its own state, result and camera, answers on its own
  queryables (env, state, camera, place), hears its own action key and nobody else's (and the
  subscriptions to its topics, every robot's included, for its publishers to send), and holds
  the liveliness token ``ling/v1/alive/robot-adapter/<id>`` only;
- ``learner`` alone puts actions, and asks the robots and hears their state and results and
  follows their liveliness tokens (it pauses a session whose robot left the bus);
- ``knowledge`` alone publishes the change feed, which only ``translator`` hears;
- ``translator`` answers on its translate queryable;
- an operator's machine (``operator``, ``operator/<name>``: ``ling status``, the demo's views)
  reads: robots' state and results, their env, state and camera, translations, and every
  liveliness token; it puts and publishes nothing;
- a service holds liveliness tokens under ``ling/v1/alive/<service>/`` only, and every identity
  may look for its own token (a container's health check runs as the container's identity);
- every service answers queries for its metrics under ``ling/v1/metrics/<service>/`` (a robot
  under its own id only), and an operator's machine may ask them all (``ling status``);
- another router of the fleet's mesh (``router``) passes everything: each router checks the
  sessions that joined it, so what reaches a router from its peer was let in at the edge.

Rules name both directions: what the router takes from an identity (ingress) and what it hands
to it (egress), so that a robot never even hears another robot's actions.

    python -m ling.security.acl --robots kuri-1,kuri-2 > router.json5

writes the whole router config for zenohd (TLS with the router's certificate, this access
control); ``ling up`` runs its router with the same (``router_config``). docs/deploy.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ling.bus import (
    CHANGES_KEY,
    METRICS_KEY,
    PREFIX,
    TRANSLATE_KEY,
    alive_key,
    alive_keys,
    robot_key,
    tls_settings,
)
from ling.limits import check_id
from ling.security import pki
from ling.settings import SettingsError

LEARNER, KNOWLEDGE, TRANSLATOR = "learner", "knowledge", "translator"
ROBOT, OPERATOR, ROUTER = pki.ROBOT, pki.OPERATOR, pki.ROUTER
#: A robot adapter's queryables and what it publishes, under ``ling.bus.robot_key``.
QUERYABLES = ("env", "state", "camera", "place")
PUBLISHED = ("state", "result", "camera")  # camera: the grant, for a camera stream
#: What an operator's machine may hear and ask of a robot.
WATCHED = ("state", "result")
ASKED = ("env", "state", "camera")
DEFAULT_LISTEN = ("tls/[::]:7447",)

#: Every message type Zenoh's access control knows: what routers of one mesh pass each other.
MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)

#: A Zenoh ACL message type -> the key expressions it is allowed on.
Allowed = Mapping[str, Sequence[str]]


@dataclass(frozen=True)
class Grant:
    """What one identity may send through the router (ingress) and be sent (egress)."""

    sends: Allowed
    hears: Allowed


@dataclass(frozen=True)
class Roster:
    """The identities the router lets in: the robots by id, the operators' machines by name."""

    robots: Sequence[str]
    operators: Sequence[str] = (OPERATOR,)

    def __post_init__(self) -> None:
        for robot in self.robots:
            check_id(robot, "robot")
        for name in self.operators:
            if name == OPERATOR:
                continue
            if not name.startswith(f"{OPERATOR}/"):
                raise SettingsError(f"an operator is {OPERATOR} or {OPERATOR}/<name>, not {name!r}")
            check_id(name.removeprefix(f"{OPERATOR}/"), "operator")


def _robots(topics: Sequence[str]) -> list[str]:
    return [f"{PREFIX}/robot/*/{topic}" for topic in topics]


def _grant(sends: Allowed, hears: Allowed) -> Grant:
    """``sends`` and ``hears``, and the declarations that what it sends needs: a publisher puts
    only once it has heard of a subscriber (a declared publisher, as the robot adapter's, sends
    nothing otherwise), so whoever may put on a key hears the subscriptions to it, and whoever
    may ask hears the queryables."""
    derived = {
        "declare_subscriber": sends.get("put", []),
        "declare_queryable": sends.get("query", []),
    }
    merged = {m: list(keys) for m, keys in hears.items()}
    for message, keys in derived.items():
        merged[message] = [
            *merged.get(message, []),
            *(k for k in keys if k not in merged.get(message, [])),
        ]
    return Grant(sends, {m: keys for m, keys in merged.items() if keys})


def _own_token(
    key: str, metrics: str, sends: Allowed, hears: Allowed, follows: Sequence[str] = ()
) -> Grant:
    """``_grant``, plus holding the liveliness token ``key`` and looking for it, following the
    tokens ``follows`` names as they come and go, and answering queries on ``metrics``."""
    own, seen = [key], [key, *follows]

    def plus(allowed: Allowed, message: str, key: str) -> list[str]:
        return [*allowed.get(message, []), key]

    return _grant(
        {
            **sends,
            "declare_queryable": plus(sends, "declare_queryable", metrics),
            "reply": plus(sends, "reply", metrics),
            "liveliness_token": own,
            "declare_liveliness_subscriber": seen,
            "liveliness_query": seen,  # a subscriber with history asks for the tokens there
        },
        {**hears, "query": plus(hears, "query", metrics), "liveliness_token": seen},
    )


def robot_grant(robot_id: str) -> Grant:
    def own(topics: Sequence[str]) -> list[str]:
        return [robot_key(robot_id, topic) for topic in topics]

    return _own_token(
        alive_key(ROBOT, robot_id),
        f"{METRICS_KEY}/{ROBOT}/{robot_id}",
        sends={
            "put": own(PUBLISHED),
            "declare_subscriber": own(["action"]),
            "declare_queryable": own(QUERYABLES),
            "reply": own(QUERYABLES),
        },
        # and the subscriptions to every robot's (the learner's, an operator's): its declared
        # publishers send only to subscriptions they heard of (``_grant``)
        hears={
            "put": own(["action"]),
            "query": own(QUERYABLES),
            "declare_subscriber": _robots(PUBLISHED),
        },
    )


def service_grants() -> dict[str, Grant]:
    """The services' grants by identity."""

    def token(service: str) -> str:
        return f"{PREFIX}/alive/{service}/**"

    def metrics(service: str) -> str:
        return f"{METRICS_KEY}/{service}/**"

    return {
        LEARNER: _own_token(
            token(LEARNER),
            metrics(LEARNER),
            sends={
                "put": _robots(["action"]),
                "query": _robots(QUERYABLES),
                "declare_subscriber": _robots(WATCHED),
            },
            hears={"put": _robots(WATCHED), "reply": _robots(QUERYABLES)},
            follows=[alive_keys(ROBOT)],
        ),
        KNOWLEDGE: _own_token(
            token(KNOWLEDGE), metrics(KNOWLEDGE), sends={"put": [CHANGES_KEY]}, hears={}
        ),
        TRANSLATOR: _own_token(
            token(TRANSLATOR),
            metrics(TRANSLATOR),
            sends={
                "declare_queryable": [TRANSLATE_KEY],
                "reply": [TRANSLATE_KEY],
                "declare_subscriber": [CHANGES_KEY],
            },
            hears={"put": [CHANGES_KEY], "query": [TRANSLATE_KEY]},
        ),
    }


def operator_grant() -> Grant:
    everyone = [f"{PREFIX}/alive/**"]
    return _grant(
        sends={
            "declare_subscriber": _robots(WATCHED),
            "query": [*_robots(ASKED), TRANSLATE_KEY, f"{METRICS_KEY}/**"],
            "declare_liveliness_subscriber": everyone,
            "liveliness_query": everyone,
        },
        hears={
            "put": _robots(WATCHED),
            "reply": [*_robots(ASKED), TRANSLATE_KEY, f"{METRICS_KEY}/**"],
            "liveliness_token": everyone,
        },
    )


def router_grant() -> Grant:
    """A peer router's: everything, both ways (the module's docstring says why)."""
    everything = {message: ["**"] for message in MESSAGES}
    return Grant(everything, everything)


def grants(roster: Roster) -> dict[str, Grant]:
    """Every identity of ``roster`` and what it may do."""
    found = {pki.robot_identity(robot): robot_grant(robot) for robot in roster.robots}
    found.update(service_grants())
    found.update({name: operator_grant() for name in roster.operators})
    found[ROUTER] = router_grant()
    return found


def access_control(roster: Roster) -> dict[str, Any]:
    """The router's ``access_control`` section: one subject per certificate name, a rule per
    message type and direction it is allowed, default deny."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for name, grant in grants(roster).items():
        subjects.append({"id": name, "cert_common_names": [name]})
        own: list[str] = []
        for flow, allowed in (("ingress", grant.sends), ("egress", grant.hears)):
            for message, keys in allowed.items():
                own.append(f"{name} {flow} {message}")
                rules.append(
                    {
                        "id": own[-1],
                        "messages": [message],
                        "flows": [flow],
                        "permission": "allow",
                        "key_exprs": list(keys),
                    }
                )
        policies.append({"id": name, "rules": own, "subjects": [name]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def nested(settings: Mapping[str, object], tree: dict[str, Any] | None = None) -> dict[str, Any]:
    """``{"a/b": 1}`` as ``{"a": {"b": 1}}``, the shape of a config file; set in ``tree``
    (a config of that shape) when given."""
    tree = {} if tree is None else tree
    for path, value in settings.items():
        *parents, last = path.split("/")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return tree


def router_config(
    roster: Roster,
    listen: Sequence[str],
    credentials: pki.Credentials,
    mesh: Sequence[str] = (),
) -> dict[str, Any]:
    """The fleet router's whole Zenoh config: router mode on ``listen``, connected to the other
    routers of its ``mesh`` (``tls/`` endpoints only, both), mutual TLS with the router's
    ``credentials``, no multicast scouting, and the access control of ``roster``."""
    if not listen:
        raise SettingsError("the router listens on tls/ endpoints, not none")
    plain = [endpoint for endpoint in (*listen, *mesh) if not endpoint.startswith("tls/")]
    if plain:
        raise SettingsError(f"the router speaks on tls/ endpoints only, not {plain}")
    tree = nested(tls_settings(credentials))
    tree.update(
        mode="router",
        listen={"endpoints": list(listen)},
        scouting={"multicast": {"enabled": False}},
        access_control=access_control(roster),
    )
    if mesh:
        tree["connect"] = {"endpoints": list(mesh)}
    return tree


def _names(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ling.security.acl``: the router's config on stdout."""
    parser = argparse.ArgumentParser(
        prog="python -m ling.security.acl",
        description="The fleet router's Zenoh config (zenohd -c FILE): mutual TLS and access "
        "control by certificate name.",
    )
    parser.add_argument("--robots", required=True, help="robot ids, comma-separated")
    parser.add_argument(
        "--operators", default=OPERATOR, help="operators' certificate names (default %(default)s)"
    )
    parser.add_argument(
        "--listen",
        default=",".join(DEFAULT_LISTEN),
        help="tls/ endpoints, comma-separated (default %(default)s)",
    )
    parser.add_argument(
        "--mesh",
        default="",
        help="the other routers' tls/ endpoints, comma-separated: a router of a mesh connects to "
        "them (default: none, a lone router)",
    )
    parser.add_argument(
        "--pki-dir",
        type=Path,
        default=pki.DEFAULT_DIR,
        help="where the router finds ca.crt, router.crt and router.key (default %(default)s)",
    )
    parser.add_argument("--ca", type=Path, help="the CA file, in place of <pki-dir>/ca.crt")
    parser.add_argument("--cert", type=Path, help="the router's certificate file")
    parser.add_argument("--key", type=Path, help="the router's private key file")
    args = parser.parse_args(argv)
    found = pki.credentials(args.pki_dir, ROUTER)
    credentials = pki.Credentials(
        args.ca or found.ca, args.cert or found.cert, args.key or found.key
    )
    try:
        roster = Roster(_names(args.robots), _names(args.operators))
        config = router_config(roster, _names(args.listen), credentials, _names(args.mesh))
    except ValueError as exc:  # SettingsError, or a bad id (InvalidArgument)
        print(f"{parser.prog}: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(config, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
