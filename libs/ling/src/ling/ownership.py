"""One owner at a time: an exclusive ``flock`` on a file, held for the life of a process.

Two learners on one session store, or two ``ling up`` on one var directory, each believe
they own what the other changes under them. The owner holds the lock as long as it runs and
writes who it is into the file; the kernel lets go when the process ends however it ends
(kill -9 included), so a file left behind never blocks the next owner. A second claimant gets
``InUse`` naming the holder from the file.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

_HOLDER_BYTES = 200  # more than "<name> (pid <n>)" ever takes


class InUse(RuntimeError):
    """Someone else holds the lock; the message names the holder."""

    def __init__(self, path: Path, holder: str) -> None:
        super().__init__(f"{path} is held by {holder}")
        self.path, self.holder = path, holder


class Ownership:
    """The lock on ``path`` (made if missing), held until ``release`` or the process ends."""

    def __init__(self, path: Path, owner: str) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, _HOLDER_BYTES, 0).decode(errors="replace").strip()
            os.close(fd)
            raise InUse(path, holder or "another process") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{owner} (pid {os.getpid()})\n".encode(), 0)
        self.path = path
        self._fd: int | None = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the only descriptor drops the flock
            self._fd = None
