"""``python -m ling.settings.docs [--check] FILE.md ...``: the settings tables of the docs.

A table is generated between two marker comments that name a settings model:

    <!-- settings: knowledge.config:KnowledgeSettings -->
    ...generated...
    <!-- /settings -->

Without ``--check`` the files are rewritten; with it nothing is written and the exit status is
1 when a table differs from its model (``make docs`` writes them, a test checks).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from pathlib import Path

from ling.settings import Settings, table

BLOCK = re.compile(
    r"(?P<open><!-- settings: (?P<model>[\w.]+:\w+) -->\n)"
    r"(?P<body>.*?)(?P<close><!-- /settings -->)",
    re.DOTALL,
)


def model_of(reference: str) -> type[Settings]:
    """The settings class of ``module:Class``."""
    module, _, name = reference.partition(":")
    found = getattr(importlib.import_module(module), name)
    if not (isinstance(found, type) and issubclass(found, Settings)):
        raise TypeError(f"{reference} is not a settings model")
    return found


def render(text: str) -> str:
    """``text`` with every marked table generated anew from its model."""

    def block(match: re.Match[str]) -> str:
        generated = table(model_of(match["model"]))
        return f"{match['open']}{generated}\n{match['close']}"

    return BLOCK.sub(block, text)


def models_in(text: str) -> list[str]:
    """The models whose tables ``text`` holds, as ``module:Class``."""
    return [match["model"] for match in BLOCK.finditer(text)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ling.settings.docs", description=__doc__)
    parser.add_argument("--check", action="store_true", help="write nothing; 1 if stale")
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args(argv)
    stale = []
    for path in args.files:
        text = path.read_text(encoding="utf-8")
        current = render(text)
        if current == text:
            continue
        stale.append(path)
        if not args.check:
            path.write_text(current, encoding="utf-8")
    if args.check and stale:
        names = ", ".join(str(p) for p in stale)
        print(f"stale settings tables in {names}: run make docs", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
