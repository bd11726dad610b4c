"""Processes that end with the one that started them. A sweep's pool starts each run as
`fibreflow run DIR` in a session of its own (so that a terminal's Ctrl-C reaches the pool, which
then stops every run at a checkpoint); killed outright itself, it could not, and its runs went on
as orphans holding their directories. A child started with ``child_env`` asks the kernel, first
thing, for SIGTERM when its parent goes (Linux's PR_SET_PDEATHSIG), which a run takes as Ctrl-C:
it writes its checkpoint and stops."""
from __future__ import annotations

import os
import signal

PARENT_ENV = "FIBREFLOW_END_WITH_PARENT"  # the parent's pid, set by the process that starts the child


def child_env(env: dict | None = None) -> dict:
    """The environment for a child that must end with this process."""
    return {**(os.environ if env is None else env), PARENT_ENV: str(os.getpid())}


def signal_on_parent_death(sig: int) -> bool:
    """Ask the kernel for ``sig`` when this process's parent dies (Linux's PR_SET_PDEATHSIG);
    False where it cannot be asked."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(sig))  # PR_SET_PDEATHSIG
        return True
    except (OSError, AttributeError):
        return False


def end_with_parent() -> None:
    """In the child: if started with ``child_env``, SIGTERM when that parent dies; and if it has
    died already (between the fork and now), SIGTERM now. Elsewhere than Linux, nothing."""
    want = os.environ.pop(PARENT_ENV, None)
    if not want or not signal_on_parent_death(signal.SIGTERM):
        return
    if str(os.getppid()) != want:  # the parent went before the request was made
        os.kill(os.getpid(), signal.SIGTERM)
