"""The repository stands alone: what it cites and reads lies inside it."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from translator.corpus import data_dir

ROOT = Path(__file__).resolve().parents[2]
#: docs/name.md, as code, configuration and other pages cite a page of the docs.
DOC_PAGE = re.compile(r"\bdocs/[a-z0-9_-]+\.md\b")
#: Places outside the repository that it once read; spelt in parts, so that this file does not
#: name them itself.
OUTSIDE = ("../" + "shared", "DESIGN" + ".md")


def tracked_text_files() -> dict[Path, str]:
    names = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.split(b"\0")
    texts = {}
    for name in filter(None, names):
        path = ROOT / name.decode()
        try:
            texts[path] = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, FileNotFoundError):
            continue  # binary, or deleted in the work tree
    return texts


def test_nothing_names_a_place_outside_the_repository() -> None:
    outside = [
        f"{path.relative_to(ROOT)}: {word}"
        for path, text in tracked_text_files().items()
        for word in OUTSIDE
        if word in text
    ]
    assert not outside


def test_every_cited_page_of_the_docs_exists() -> None:
    cited = {
        page: path.relative_to(ROOT)
        for path, text in tracked_text_files().items()
        if path.name != "test_standalone.py"
        for page in DOC_PAGE.findall(text)
    }
    missing = {page: str(where) for page, where in cited.items() if not (ROOT / page).is_file()}
    assert not missing


def test_the_corpus_ships_with_its_licence_and_attribution() -> None:
    corpus = data_dir()
    for name in ("symbolic_batch12_noperm.csv", "cleanup_corlw.csv", "NOTICE.md"):
        assert (corpus / name).is_file(), name
    assert "MIT License" in (corpus / "LICENSE.txt").read_text(encoding="utf-8")
