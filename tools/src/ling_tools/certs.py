"""``ling certs`` and ``ling token``: the fleet's credentials, from the operator's machine.

    ling certs init [NAME ...]          a development CA, the fleet's certificates and token key
    ling certs issue NAME [--host H]    one more certificate (a robot: robot-adapter/<id>)
    ling certs rotate [--ca]            every certificate anew (and the CA with --ca)
    ling certs list                     who has a certificate, and until when
    ling token issue TRAINER [--admin]  a trainer's token, printed (export it as LING_TOKEN)

They work in LING_PKI_DIR (var/pki by default); keys are written readable by their owner only.
Production may keep its CA elsewhere (cert-manager on Kubernetes, docs/security.md) and use
``ling token issue`` with the fleet's token key alone.
"""

from __future__ import annotations

import argparse
import datetime
from pathlib import Path

from cryptography import x509

from ling.security import pki, tokens
from ling_tools.launcher import OPERATOR, ROUTER, SERVICES

DEFAULT_NAMES = (
    *SERVICES,
    ROUTER,
    OPERATOR,
    *(pki.robot_identity(r) for r in ("kuri-1", "kuri-2")),
)


def add_commands(certs: argparse.ArgumentParser, token: argparse.ArgumentParser) -> None:
    actions = certs.add_subparsers(dest="action", required=True, metavar="ACTION")
    init = actions.add_parser("init", help="the CA and every missing certificate")
    init.add_argument(
        "names", nargs="*", default=list(DEFAULT_NAMES), help="identities (default: ling up's)"
    )
    issue = actions.add_parser("issue", help="issue (or reissue) one certificate")
    issue.add_argument("name", help="knowledge, robot-adapter/kuri-3, operator, ...")
    issue.add_argument(
        "--host", action="append", default=[], help="a DNS name or IP it serves on (repeat)"
    )
    issue.add_argument("--days", type=int, default=pki.LEAF_DAYS)
    rotate = actions.add_parser("rotate", help="reissue every certificate")
    rotate.add_argument("--ca", action="store_true", help="with a new CA (every process restarts)")
    actions.add_parser("list", help="the certificates and when they expire")

    what = token.add_subparsers(dest="action", required=True, metavar="ACTION")
    issue_token = what.add_parser("issue", help="sign a token for a trainer")
    issue_token.add_argument("trainer")
    issue_token.add_argument("--fleet", default="home", help="the trainer's fleet (default home)")
    issue_token.add_argument("--admin", action="store_true", help="may act for the fleet")
    issue_token.add_argument("--days", type=float, default=tokens.DEFAULT_TTL.days)


def run_certs(args: argparse.Namespace, directory: Path) -> int:
    if args.action == "init":
        issued = pki.ensure(directory, args.names)
        tokens.ensure_signing_key(directory)
        print(f"{directory}: CA, token key and {len(args.names)} certificates", end="")
        print(f" ({', '.join(issued)} issued now)" if issued else " (all current)")
    elif args.action == "issue":
        found = pki.issue(directory, args.name, (*pki.LOOPBACK, *args.host), args.days)
        print(f"issued {found.cert} and {found.key}")
    elif args.action == "rotate":
        names = pki.rotate(directory, new_ca=args.ca)  # each for the hosts it served on
        print(f"reissued {len(names)} certificates{' and the CA' if args.ca else ''}")
    else:
        for name in pki.leaves(directory):
            certificate = x509.load_pem_x509_certificate(
                pki.credentials(directory, name).cert.read_bytes()
            )
            until = certificate.not_valid_after_utc.date().isoformat()
            print(f"{name:32} until {until}")
    return 0


def run_token(args: argparse.Namespace, directory: Path) -> int:
    key = directory / tokens.PRIVATE_KEY
    if not key.exists():
        print(f"ling token: no token key at {key}: run `ling certs init` first")
        return 1
    role = "admin" if args.admin else "trainer"
    ttl = datetime.timedelta(days=args.days)
    print(tokens.issue_token(key, args.trainer, args.fleet, role, ttl))
    return 0
