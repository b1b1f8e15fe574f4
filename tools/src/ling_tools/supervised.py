"""``python -m ling_tools.supervised PARENT MODULE [ARG...]``: ``python -m MODULE`` as a child
of the launcher (pid PARENT) that dies with it, however the launcher ends (kill -9 included).

The launcher stops its children in order when it is told to; when it is killed nobody is left
to do that, and a fleet whose services outlive it keeps its ports and stores from the next
``ling up``. So the child asks Linux for a signal when its parent dies (prctl
PR_SET_PDEATHSIG) before any of the service's code runs. Set here in the child rather than in a
``preexec_fn``: between fork and exec of a process with threads (the launcher's Zenoh router)
only async-signal-safe code may run. The signal is SIGKILL: nobody would stop a service that
hangs on SIGTERM, and every store survives a crash. A parent that died before the signal was
set has left an orphan already (its parent pid is no longer PARENT): it exits at once.

Linux sends the signal when the *thread* that started the child ends: the launcher starts its
services from a thread that lives as long as they should (the main thread).
"""

from __future__ import annotations

import ctypes
import os
import runpy
import signal
import sys

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with(parent: int) -> None:
    """SIGKILL to this process when its parent thread ends; SystemExit if it has already."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        error = ctypes.get_errno()
        raise OSError(error, f"prctl(PR_SET_PDEATHSIG): {os.strerror(error)}")
    if os.getppid() != parent:
        sys.exit(f"the launcher (pid {parent}) is gone: not starting")


def main() -> None:
    parent, module, *args = sys.argv[1:]
    die_with(int(parent))
    sys.argv = [module, *args]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
