"""Sweep worker processes end when the sweep ends, whatever ends it (SIGKILL included).

A local sweep's workers are forked from a forkserver, which the sweep process starts. On Linux
each of them asks the kernel (``prctl(PR_SET_PDEATHSIG, SIGKILL)``) to be killed when its parent
dies: the forkserver when the sweep process dies, a worker when the forkserver dies. Killing the
sweep with SIGKILL therefore ends the whole tree within milliseconds, and the resource tracker,
whose pipe they all held, sees end-of-file and exits too. Between ``fork`` and ``prctl`` the
parent may already be gone; each process checks its parent afterwards and exits if it changed.

The sweep process names itself in the environment (:data:`OWNER_ENV`) before it starts the pool;
this module, preloaded by the forkserver, arms the forkserver at import. Workers call
:func:`arm_worker` from the pool initializer. Elsewhere (macOS, the sweep process itself) nothing
happens; the sweep lock then also records the workers' pids (:mod:`gpcbench.sweep.execute`).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["MAIN_ENV", "OWNER_ENV", "arm_worker", "die_with_parent"]

#: Environment variable holding the pid of the sweep process that owns the pool.
OWNER_ENV = "GPCBENCH_SWEEP_OWNER"
#: Environment variable holding the path of the sweep process's main script (:mod:`gpcbench.sweep.warmup`).
MAIN_ENV = "GPCBENCH_SWEEP_MAIN"
_PR_SET_PDEATHSIG = 1
#: Pid of the process that imported this module (the forkserver, for forked workers).
_IMPORTER = os.getpid()


def die_with_parent(expected_parent: int) -> bool:
    """Have the kernel SIGKILL this process when its parent dies; exit now if it already has.

    Parameters
    ----------
    expected_parent : int
        Pid the parent must have; a different one means the parent died before the call.

    Returns
    -------
    bool
        True if armed (Linux), False where ``prctl`` does not exist.
    """
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
        return False
    if os.getppid() != expected_parent:
        os._exit(1)
    return True


def arm_worker() -> None:
    """Arm a pool worker: its parent is the forkserver (forked) or the sweep process (spawned)."""
    owner = os.environ.get(OWNER_ENV, "")
    if _IMPORTER != os.getpid():  # forked from the forkserver, which imported this module
        die_with_parent(_IMPORTER)
    elif owner.isdigit():  # spawned: this process imported the module itself
        die_with_parent(int(owner))


def _arm_server() -> None:
    owner = os.environ.get(OWNER_ENV, "")
    if owner.isdigit() and int(owner) != os.getpid():
        # imported in a process the sweep started (the forkserver, or a spawned worker)
        die_with_parent(int(owner))


_arm_server()
