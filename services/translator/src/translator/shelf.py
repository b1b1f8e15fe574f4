"""The fine-tuned versions on disk, so that what a translator learned outlives its process.

Every model the translator swaps in after learning is written to
``<folder>/<base>-v<version>.pt``, ``base`` naming the checkpoint it was fine-tuned from
(atomically; the newest ``KEEP`` stay). At start the newest readable one of the checkpoint being
served is loaded instead of the checkpoint itself. Replicas may share the folder (Compose's scaled
translators share one volume): each writes its own partial file, and a restarted replica serves
the newest version any of them saved. Versions of another checkpoint (the bootstrap
model was retrained, another image) are never served, and are removed at the first save: what
the fleet taught comes back through the knowledge replay (``replay.py``), what an operator
taught through Learn alone does not.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import re
import time
from pathlib import Path

from translator.engine import Translator

log = logging.getLogger(__name__)
#: Versions kept on disk: the one served and two to fall back on should it be unreadable.
KEEP = 3
#: A partial file older than this was left by a crash; a younger one may be another replica's
#: write under way (a save takes well under a second).
STALE_PARTIAL_S = 600.0
_NAME = re.compile(r"([0-9a-f]{16})-v(\d+)\.pt")


def digest(path: Path) -> str:
    """What identifies a checkpoint: the first 16 hex digits of its SHA-256."""
    sha = hashlib.sha256()
    with path.open("rb") as file:
        while block := file.read(1 << 20):
            sha.update(block)
    return sha.hexdigest()[:16]


class Shelf:
    """The versions in ``folder`` fine-tuned from the checkpoint whose digest is ``base``."""

    def __init__(self, folder: Path, base: str) -> None:
        self.folder, self.base = folder, base

    def versions(self) -> list[Path]:
        """This base's saved versions, newest first."""
        found = [(int(m[2]), p) for m, p in self._files() if m[1] == self.base]
        return [path for _, path in sorted(found, reverse=True)]

    def newest(self) -> Translator | None:
        """The newest readable version of this base; None when there is none. One that cannot
        be read is renamed ``*.unreadable``, kept for a look but never loaded or counted; one
        this process may not read is passed over and left. The folder is listed again when
        another replica's save pruned what was listed."""
        for _ in range(3):
            pruned = False
            for path in self.versions():
                try:
                    return Translator.load(path)
                except FileNotFoundError:
                    pruned = True
                except PermissionError as exc:  # another user's: not damaged, not ours
                    log.warning("%s cannot be read (%s): passed over", path, exc)
                except Exception as exc:  # a damaged file must not keep the service down
                    aside = path.with_name(path.name + ".unreadable")
                    log.warning("%s cannot be read (%s): moved to %s", path, exc, aside.name)
                    with contextlib.suppress(FileNotFoundError):  # another replica's move
                        path.replace(aside)
            if not pruned:
                break
        return None

    def save(self, translator: Translator) -> Path:
        """Write ``translator`` as its version; then drop all but this base's newest KEEP (the
        one written always stays), other bases' versions and writes a crash left half done
        (``STALE_PARTIAL_S``)."""
        path = self.folder / f"{self.base}-v{int(translator.meta['version']):06d}.pt"
        translator.save(path)
        kept = {path, *[p for p in self.versions() if p != path][: KEEP - 1]}
        for _, old in self._files():
            if old not in kept:
                old.unlink(missing_ok=True)
        for torn in self.folder.glob("*.partial"):
            try:
                if time.time() - torn.stat().st_mtime > STALE_PARTIAL_S:
                    torn.unlink()
            except FileNotFoundError:  # its writer finished, or another sweep took it
                pass
        return path

    def _files(self) -> list[tuple[re.Match[str], Path]]:
        if not self.folder.is_dir():
            return []
        return [(m, p) for p in self.folder.iterdir() if (m := _NAME.fullmatch(p.name))]


def served_from(checkpoint: Path, folder: Path) -> tuple[Translator, Shelf]:
    """The model to serve and the shelf its next versions go to: the newest saved version
    fine-tuned from ``checkpoint``, else the checkpoint itself."""
    shelf = Shelf(folder, digest(checkpoint))
    model = shelf.newest()
    if model is None:
        model = Translator.load(checkpoint)
        model.meta["base"] = shelf.base
    return model, shelf
