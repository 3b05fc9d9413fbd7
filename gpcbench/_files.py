r"""The one way gpcbench opens a file it did not write itself: a regular file, of bounded size.

Every input — a config or sweep YAML, a trajectory CSV, a run.mcap, a metrics.json or sweep.json —
is opened with :func:`open_regular` or read with :func:`read_bounded`. The file is opened without
blocking (a FIFO with no writer does not hang) and checked with ``fstat`` on the open descriptor
(no race between the check and the read): a FIFO, a device (``/dev/zero``), a socket or a
directory is refused with one line, and so is a file above its size cap. Reads never go past the
cap, so a file that grows while it is read cannot exhaust memory either.

Errors are raised as the caller's error class (``ConfigError`` at the config edge, ``RunLogError``
for run logs, ``ValueError`` elsewhere), with a message naming the file.

Examples
--------
>>> import tempfile, os
>>> path = os.path.join(tempfile.mkdtemp(), "a.yaml")
>>> with open(path, "w") as fh:
...     _ = fh.write("name: demo\n")
>>> read_bounded(path, 1000, "config")
b'name: demo\n'
>>> read_bounded("/dev/zero", 1000, "config")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
ValueError: /dev/zero: is a character device, expected a regular config file
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = ["MAX_CSV_BYTES", "MAX_JSON_BYTES", "MAX_MCAP_BYTES", "MAX_YAML_BYTES", "open_regular",
           "read_bounded", "read_text_bounded", "replacing"]

#: Largest config or sweep YAML file [bytes].
MAX_YAML_BYTES = 1_000_000
#: Largest trajectory CSV [bytes] (a 2-hour trajectory at 50 Hz with every column is ~60 MB).
MAX_CSV_BYTES = 64_000_000
#: Largest JSON file gpcbench reads back (metrics.json, meta.json, sweep.json, plan.json) [bytes].
MAX_JSON_BYTES = 64_000_000
#: Largest run.mcap / plan.mcap [bytes] (a 2-hour run with its 3D scene is ~1.5 GB).
MAX_MCAP_BYTES = 8_000_000_000

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _describe(mode: int) -> str:
    for test, text in _KINDS:
        if test(mode):
            return text
    return "not a regular file"


def _size_text(n: int) -> str:
    return f"{n / 1e9:g} GB" if n >= 1e9 else (f"{n / 1e6:g} MB" if n >= 1e6 else f"{n} bytes")


def open_regular(path: str | os.PathLike[str], max_bytes: int, what: str,
                 error: type[Exception] = ValueError) -> tuple[BinaryIO, int]:
    """Open a regular file for binary reading after checking its type and size.

    Parameters
    ----------
    path : str or path
        The file; a symlink is followed, and what it points to must be a regular file.
    max_bytes : int
        Size cap [bytes].
    what : str
        What the file is, for messages ("config", "trajectory CSV").
    error : exception class
        Raised with a one-line message naming the file.

    Returns
    -------
    (file object, int)
        The open file (the caller closes it) and its size [bytes].

    Raises
    ------
    error
        Missing or unreadable file, not a regular file, or larger than ``max_bytes``.
    """
    where = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{where}: no such file") from None
    except IsADirectoryError:
        raise error(f"{where}: is a directory, expected a regular {what} file") from None
    except OSError as exc:
        raise error(f"{where}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{where}: is {_describe(info.st_mode)}, expected a regular {what} file")
        if info.st_size > max_bytes:
            raise error(f"{where}: file is {_size_text(info.st_size)}; a {what} file is limited to "
                        f"{_size_text(max_bytes)}")
        flags = fcntl.fcntl(fd, fcntl.F_GETFL)
        fcntl.fcntl(fd, fcntl.F_SETFL, flags & ~os.O_NONBLOCK)
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    return fh, info.st_size


def read_bounded(path: str | os.PathLike[str], max_bytes: int, what: str,
                 error: type[Exception] = ValueError) -> bytes:
    """Read a whole regular file of at most ``max_bytes`` bytes (see :func:`open_regular`).

    Parameters
    ----------
    path : str or path
        The file.
    max_bytes : int
        Size cap [bytes]; a file that grows past it while read is refused too.
    what : str
        What the file is, for messages.
    error : exception class
        Raised with a one-line message naming the file.

    Returns
    -------
    bytes
        The content.
    """
    fh, _ = open_regular(path, max_bytes, what, error)
    try:
        with fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"{path}: file is larger than {_size_text(max_bytes)}, the limit of a {what} file")
    return data


def read_text_bounded(path: str | os.PathLike[str], max_bytes: int, what: str,
                      error: type[Exception] = ValueError) -> str:
    """Read a UTF-8 text file with :func:`read_bounded`; invalid UTF-8 is refused naming the byte.

    Examples
    --------
    >>> read_text_bounded("/nonexistent/x.csv", 10, "trajectory CSV")
    Traceback (most recent call last):
    ...
    ValueError: /nonexistent/x.csv: no such file
    """
    raw = read_bounded(path, max_bytes, what, error)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{Path(path)}: not UTF-8 text (byte {exc.start})") from None


@contextlib.contextmanager
def replacing(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a hidden temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    Whatever ends the block early — an exception, a full disk, SIGINT/SIGTERM (raised as
    ``KeyboardInterrupt``) — the temporary file is removed and ``path`` keeps its old content (or
    stays absent): a file under its final name is always complete. Figures, JSON and CSV outputs
    are all written this way.

    Examples
    --------
    >>> import tempfile
    >>> target = Path(tempfile.mkdtemp()) / "out.txt"
    >>> with replacing(target) as tmp:
    ...     _ = tmp.write_text("done")
    >>> target.read_text(), sorted(p.name for p in target.parent.iterdir())
    ('done', ['out.txt'])
    """
    final = Path(path)
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, final)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
