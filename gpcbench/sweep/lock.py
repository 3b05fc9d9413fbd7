"""The sweep lock (one writer per sweep directory) and the staging area of half-written variants.

``DIR/.sweep.lock`` holds ``pid host`` of the sweep writing ``DIR`` and then the pids of its
workers, one a line. A second sweep refuses the directory while the lock's owner lives, and takes
a dead owner's lock over only once every recorded worker is gone too, so ``--resume`` never runs
beside workers of a killed sweep that still write. Variants run into ``DIR/runs/.staging``; the
lock holder removes what killed runs left there (``.incomplete-*``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
from collections.abc import Iterator
from pathlib import Path

from gpcbench._files import read_text_bounded
from gpcbench._text import printable
from gpcbench.errors import ConfigError

__all__ = ["LOCK", "STAGING", "Lock", "clean_staging", "sweep_lock"]

STAGING = ".staging"
LOCK = ".sweep.lock"


class Lock:
    """The sweep lock ``DIR/.sweep.lock``: first line ``pid host`` of the sweep, then one worker pid a line."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def add_pids(self, pids: list[int]) -> None:
        """Record worker pids: a later sweep takes the lock over only once they are all gone."""
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write("".join(f"\n{pid}" for pid in pids))


@contextlib.contextmanager
def sweep_lock(out: Path) -> Iterator[Lock]:
    """Refuse a second sweep writing into the same directory; a dead owner's lock is taken over.

    The lock is taken over only when the sweep that wrote it and every worker it recorded are gone
    (a worker outliving a killed sweep could still be writing a variant).
    """
    path = out / LOCK
    me = f"{os.getpid()} {socket.gethostname()}"
    for _attempt in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                text = read_text_bounded(path, 1_000_000, "sweep lock")
            except ValueError:
                text = ""
            first, *rest = text.splitlines() or [""]
            pid_text, _, host = first.partition(" ")
            workers = [int(p) for p in rest if p.strip().isdigit()]
            if host == socket.gethostname() and pid_text.isdigit() and not _alive(int(pid_text)):
                alive = [p for p in workers if _alive(p)]
                if not alive:
                    path.unlink(missing_ok=True)
                    continue
                raise ConfigError(
                    f"--out {out}: workers of an ended sweep (pids {', '.join(map(str, alive))}) are still "
                    f"running; wait for them to end, or end them, before --resume"
                ) from None
            raise ConfigError(
                f"--out {out}: another sweep (pid {printable(pid_text)} on {printable(host) or '?'}) is writing "
                f"to it; if it is gone, delete {path}"
            ) from None
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(me)
        break
    try:
        yield Lock(path)
    finally:
        path.unlink(missing_ok=True)


def clean_staging(runs: Path) -> None:
    """Remove half-written variant runs (``.staging/.incomplete-*``); only the lock holder calls this."""
    staging = runs / STAGING
    if not staging.is_dir() or staging.is_symlink():
        return
    for leftover in staging.glob(".incomplete-*"):
        if leftover.is_dir() and not leftover.is_symlink():
            shutil.rmtree(leftover, ignore_errors=True)


def _alive(pid: int) -> bool:
    """Tell whether ``pid`` runs; a zombie (dead, not yet reaped by its new parent) does not."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[:1] not in (["Z"], ["X"])
