"""The sweep lock (one writer per sweep directory) and the staging area of half-written variants.

``DIR/.sweep.lock`` holds ``pid host`` of the sweep writing ``DIR`` and then the pids of its
workers, one a line. A second sweep refuses the directory while the lock's owner lives, and takes
a dead owner's lock over only once every recorded worker is gone too, so ``--resume`` never runs
beside workers of a killed sweep that still write. Variants run into ``DIR/runs/.staging``; the
lock holder removes what killed runs left there (``.incomplete-*``).

On object storage (``--out s3://...``) the lock is an object written after checking that there is
none: check-then-write, not atomic (two sweeps started in the same instant into one prefix can both
take it); a dead owner's lock is taken over as above when it was written on this host.
"""

from __future__ import annotations

import contextlib
import os
import socket
from collections.abc import Iterator
from pathlib import Path

from gpcbench._text import printable
from gpcbench.errors import ConfigError
from gpcbench.storage import STAGING, Store

__all__ = ["LOCK", "STAGING", "Lock", "sweep_lock"]

LOCK = ".sweep.lock"
#: Locks this process held but could not remove (the storage failed): ended, whatever the pid says.
_ENDED: set[tuple[str, str]] = set()


class Lock:
    """The sweep lock ``DIR/.sweep.lock``: first line ``pid host`` of the sweep, then one worker pid a line."""

    def __init__(self, store: Store) -> None:
        self.store = store

    def add_pids(self, pids: list[int]) -> None:
        """Record worker pids: a later sweep takes the lock over only once they are all gone.

        Only local workers write into the sweep directory (their staging); on object storage the
        client alone publishes, so there is nothing to record.
        """
        if self.store.local:
            with open(self.store.local_path(LOCK), "a", encoding="utf-8") as fh:
                fh.write("".join(f"\n{pid}" for pid in pids))


def _create(store: Store, text: str) -> bool:
    """Create the lock holding ``text``; False if there is one already."""
    if not store.local:
        if store.exists(LOCK):
            return False
        store.write_bytes(LOCK, text.encode())
        return True
    try:
        fd = os.open(store.local_path(LOCK), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(text)
    return True


@contextlib.contextmanager
def sweep_lock(out: Path | Store) -> Iterator[Lock]:
    """Refuse a second sweep writing into the same directory; a dead owner's lock is taken over.

    The lock is taken over only when the sweep that wrote it and every worker it recorded are gone
    (a worker outliving a killed sweep could still be writing a variant).
    """
    store = out if isinstance(out, Store) else Store(out)
    path = f"{store.url}/{LOCK}"
    me = f"{os.getpid()} {socket.gethostname()}"
    for _attempt in range(2):
        if not _create(store, me):
            try:
                text = store.read_bytes(LOCK, 1_000_000, "sweep lock").decode("utf-8", "replace")
            except ValueError:
                text = ""
            first, *rest = text.splitlines() or [""]
            pid_text, _, host = first.partition(" ")
            workers = [int(p) for p in rest if p.strip().isdigit()]
            ended = (first, store.url) in _ENDED
            if host == socket.gethostname() and pid_text.isdigit() and (ended or not _alive(int(pid_text))):
                alive = [p for p in workers if _alive(p)]
                if not alive:
                    store.remove(LOCK)
                    continue
                raise ConfigError(
                    f"--out {out}: workers of an ended sweep (pids {', '.join(map(str, alive))}) are still "
                    f"running; wait for them to end, or end them, before --resume"
                ) from None
            raise ConfigError(
                f"--out {out}: another sweep (pid {printable(pid_text)} on {printable(host) or '?'}) is writing "
                f"to it; if it is gone, delete {path}"
            ) from None
        break
    try:
        yield Lock(store)
    finally:
        # The storage may be what failed: a lock left behind is taken over by the next --resume
        # (in this process too: it remembers the lock as ended).
        try:
            store.remove(LOCK)
        except Exception:  # noqa: BLE001
            _ENDED.add((me, store.url))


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
