"""A Zenoh router, started like Eclipse's ``zenohd``: ``-c`` a JSON5 config, ``-l`` and ``-e``.

Where the ``eclipse/zenoh`` image can be pulled, it is the fleet's router. Where no registry can
be reached, zenohd cannot be installed (it is not on the package index), but eclipse-zenoh's
wheel routes as well as zenohd does when its session is opened in router mode: this is that
session, for the ``ling/zenohd`` image and for anyone without zenohd. It accepts the same
config file (``deploy/zenoh/router.json5``, made by ``python -m ling.security.acl``).

  python -m ling.router -c router.json5
  python -m ling.router -c router.json5 -l tls/127.0.0.1:7447

Exit status 0 after SIGTERM or SIGINT, 2 for a config Zenoh refuses.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading

import zenoh

from ling.logs import setup_logging

log = logging.getLogger("ling.router")


def config(path: str | None, listen: list[str], connect: list[str]) -> zenoh.Config:
    """The config file's settings in router mode; ``-l`` and ``-e`` replace its endpoints, as
    zenohd's do."""
    conf = zenoh.Config.from_file(path) if path else zenoh.Config()
    conf.insert_json5("mode", '"router"')
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m ling.router",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-c", "--config", help="a Zenoh JSON5 config file (zenohd's format)")
    parser.add_argument(
        "-l", "--listen", action="append", default=[], help="an endpoint to listen on (repeat)"
    )
    parser.add_argument(
        "-e", "--connect", action="append", default=[], help="an endpoint to connect to (repeat)"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    setup_logging("zenohd")
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    try:
        conf = config(args.config, args.listen, args.connect)
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        where = f"{args.config}: " if args.config else ""
        print(f"zenohd: {where}{exc}", file=sys.stderr)
        return 2
    with session:
        log.info(
            "routing as %s, listening on %s", session.info.zid(), conf.get_json("listen/endpoints")
        )
        stop.wait()
        log.info("stopping")
    return 0


if __name__ == "__main__":
    sys.exit(main())
