"""Where run and sweep directories live: a local folder, or any fsspec URL (``s3://``, ``gs://``, ``file://``).

Complete or absent
------------------
A local directory is written under a hidden temporary name and renamed when whole: one
``rename``, atomic on a POSIX file system. Object storage has neither directories nor rename: a
"directory" is a key prefix, each object PUT is atomic on its own (a reader sees the old object or
the new one, never a part), but no group of objects appears at once, and a copy is a new PUT per
object. So a directory on object storage is published in three steps:

1. its files are uploaded under ``<parent>/.staging/<random>/`` (a hidden key nobody reads);
2. they are copied (server side) to ``<parent>/<name>/``;
3. the completion marker ``<parent>/<name>/.complete`` (a JSON list of the files and sizes) is
   written last.

Every reader here (``--resume``, ``report``, ``sweep merge``) treats a prefix without the marker as
absent. A client killed between 2 and 3 leaves final keys without a marker: absent to gpcbench,
visible to ``aws s3 ls``; the next ``--resume`` replaces them. Replacing a published directory
removes its marker first, so it is absent, never half old and half new. Not atomic on object
storage: two writers racing for one name (the ``-2`` suffix and the sweep lock are check-then-write
there), and a listing taken while a directory is published.

Credentials and endpoints come from the fsspec implementation's usual sources (for s3fs:
``AWS_ACCESS_KEY_ID``/``AWS_SECRET_ACCESS_KEY``, ``AWS_ENDPOINT_URL``, ``~/.aws``); s3fs is the
optional extra ``gpcbench[cloud]``.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from gpcbench._files import MAX_MCAP_BYTES, read_bounded, replacing
from gpcbench._text import printable
from gpcbench.errors import ConfigError, GpcbenchError

__all__ = ["MARKER", "STAGING", "StorageError", "Store", "is_remote"]

#: The completion marker of a directory on object storage (written last).
MARKER = ".complete"
#: Hidden folder beside published directories where they are staged.
STAGING = ".staging"


class StorageError(GpcbenchError, OSError):
    """The storage behind ``--out`` failed while gpcbench used it (connection lost; exit code 1)."""


def is_remote(location: str | Path) -> bool:
    """Tell whether ``location`` is a URL other than ``file://`` (``s3://bucket/prefix``, ``gs://...``, ``memory://...``).

    Examples
    --------
    >>> is_remote("s3://bucket/runs"), is_remote("runs"), is_remote("file:///tmp/runs")
    (True, False, False)
    """
    text = str(location)
    return "://" in text and not text.startswith("file://")


class Store:
    """A directory on the local disk or behind an fsspec URL; paths inside it are ``/``-separated.

    Parameters
    ----------
    location : str or Path
        A local path, ``file://`` URL, or a URL of any installed fsspec file system.
    what : str
        How messages name the location (``--out``, ``sweep merge``).

    Examples
    --------
    >>> import tempfile
    >>> store = Store(tempfile.mkdtemp())
    >>> store.publish("run-1", {"metrics.json": b"{}", "figures/a.txt": b"x"})
    >>> store.complete("run-1"), store.read_bytes("run-1/metrics.json", 10), store.listdir("run-1")
    (True, b'{}', ['figures', 'metrics.json'])
    """

    def __init__(self, location: str | Path, what: str = "--out") -> None:
        text = str(location)
        self.what = what
        self.local = not is_remote(text)
        if self.local:
            self.path = Path(text[len("file://"):] if text.startswith("file://") else text)
            self.url = str(self.path)
            return
        try:
            import fsspec

            # a fresh instance: credentials and endpoint are read now, listings are not cached from before
            self.fs, root = fsspec.core.url_to_fs(text, skip_instance_cache=True)
        except ImportError as exc:  # the URL's protocol needs a package (s3fs: gpcbench[cloud])
            raise ConfigError(f"{what} {printable(text)}: {exc} (pip install 'gpcbench[cloud]')") from None
        except ValueError as exc:
            raise ConfigError(f"{what} {printable(text)}: {printable(str(exc))}") from None
        self.root = root.rstrip("/")
        self.url = text.rstrip("/")

    def __str__(self) -> str:
        return self.url

    # ------------------------------------------------------------------ naming
    def _key(self, rel: str) -> str:
        return f"{self.root}/{rel}" if rel else self.root

    def local_path(self, rel: str = "") -> Path:
        """Return the local path of ``rel`` (local stores only)."""
        return self.path / rel if rel else self.path

    @contextlib.contextmanager
    def _errors(self, rel: str, action: str) -> Iterator[None]:
        """One line per failure: a missing bucket or refused credentials are bad input, the rest exit 1."""
        where = f"{self.what} {printable(self.url)}"
        try:
            yield
        except (GpcbenchError, FileExistsError):
            raise
        except FileNotFoundError as exc:
            if "bucket" in str(exc).lower():
                raise ConfigError(f"{where}: the bucket does not exist ({printable(str(exc))[:120]})") from None
            raise
        except PermissionError as exc:
            raise ConfigError(f"{where}: access denied while trying to {action} (check the credentials: "
                              f"{printable(str(exc))[:120]})") from None
        except Exception as exc:  # noqa: BLE001 - connection errors of any fsspec backend
            if self.local and isinstance(exc, OSError):
                raise
            raise StorageError(f"{where}: storage unreachable, cannot {action} {printable(rel) or 'it'} "
                               f"({type(exc).__name__}: {printable(str(exc))[:160]})") from None

    def check(self) -> None:
        """Refuse, before anything runs, a URL whose bucket is missing or whose credentials are refused.

        ConfigError for those (bad input, exit 2), StorageError when the storage cannot be reached.
        """
        if self.local:
            return
        top = self.root.lstrip("/").split("/")[0]
        with self._errors("", "list"):
            try:
                self.fs.ls(top, detail=False)
            except FileNotFoundError as exc:
                if "bucket" in str(exc).lower():
                    raise
                # the prefix is not there yet: it will be created

    # ------------------------------------------------------------------ reading
    def exists(self, rel: str = "") -> bool:
        """Tell whether a file or directory ``rel`` exists (complete or not)."""
        if self.local:
            return os.path.lexists(self.local_path(rel))
        with self._errors(rel, "read"):
            return bool(self.fs.exists(self._key(rel)))

    def is_file(self, rel: str) -> bool:
        """Tell whether ``rel`` is a regular file (not a symlink) or an object."""
        if self.local:
            p = self.local_path(rel)
            return p.is_file() and not p.is_symlink()
        with self._errors(rel, "read"):
            return bool(self.fs.isfile(self._key(rel)))

    def complete(self, rel: str = "") -> bool:
        """Tell whether the directory ``rel`` is published whole (locally: it exists under its final name)."""
        if self.local:
            p = self.local_path(rel)
            return p.is_dir() and not p.is_symlink()
        return self.is_file(f"{rel}/{MARKER}" if rel else MARKER)

    def listdir(self, rel: str = "") -> list[str]:
        """Sorted names inside the directory ``rel`` (empty if there is none)."""
        if self.local:
            p = self.local_path(rel)
            return sorted(c.name for c in p.iterdir()) if p.is_dir() else []
        with self._errors(rel, "list"):
            key = self._key(rel)
            if not self.fs.isdir(key):
                return []
            return sorted({str(e).rstrip("/").rsplit("/", 1)[-1] for e in self.fs.ls(key, detail=False)})

    def read_bytes(self, rel: str, limit: int, what: str = "file") -> bytes:
        """Read the file ``rel`` (at most ``limit`` bytes; ValueError if it is missing or larger)."""
        if self.local:
            return read_bounded(self.local_path(rel), limit, what)
        with self._errors(rel, "read"):
            key = self._key(rel)
            try:
                size = self.fs.size(key)
            except FileNotFoundError:
                raise ValueError(f"{self.url}/{rel}: no such file") from None
            if size is None or size > limit:
                raise ValueError(f"{self.url}/{rel}: larger than the {limit} bytes a {what} may have")
            return bytes(self.fs.cat_file(key))

    def download(self, rel: str, dest: Path) -> Path:
        """Copy the complete directory ``rel`` into the new local folder ``dest`` (ValueError if absent)."""
        if not self.complete(rel):
            raise ValueError(f"{self.url}/{rel}".rstrip("/") + ": no such (complete) directory")
        if self.local:
            shutil.copytree(self.local_path(rel), dest, symlinks=True)
            return dest
        with self._errors(rel, "download"):
            base = self._key(rel)
            found = self.fs.find(base, detail=True)
            if sum(int(e.get("size") or 0) for e in found.values()) > MAX_MCAP_BYTES:
                raise ValueError(f"{self.url}/{rel}: larger than {MAX_MCAP_BYTES} bytes")
            dest.mkdir(parents=True)
            for key in found:
                name = key[len(base):].lstrip("/")
                if not name or any(part in ("", ".", "..") for part in name.split("/")):
                    continue
                if name.rsplit("/", 1)[-1] == MARKER or name.startswith(STAGING + "/"):
                    continue
                target = dest / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(self.fs.cat_file(key))
        return dest

    # ------------------------------------------------------------------ writing
    def write_bytes(self, rel: str, data: bytes) -> None:
        """Write one file whole (locally under a temporary name and renamed; remotely one PUT)."""
        if self.local:
            path = self.local_path(rel)
            path.parent.mkdir(parents=True, exist_ok=True)
            with replacing(path) as tmp:
                tmp.write_bytes(data)
            return
        with self._errors(rel, "write"):
            self.fs.pipe_file(self._key(rel), data)

    def write_json(self, rel: str, data: dict[str, Any]) -> None:
        """Write JSON (indented, NaN refused) whole."""
        self.write_bytes(rel, (json.dumps(data, indent=2, allow_nan=False) + "\n").encode())

    def remove(self, rel: str) -> None:
        """Remove the file or directory ``rel`` if it is there."""
        if self.local:
            p = self.local_path(rel)
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            elif os.path.lexists(p):
                p.unlink()
            return
        with self._errors(rel, "remove"):
            key = self._key(rel)
            if self.fs.exists(key):
                self.fs.rm(key, recursive=True)

    def upload(self, rel: str, local_dir: Path) -> None:
        """Write every file of ``local_dir`` under ``rel``, one file at a time (each whole)."""
        for path in sorted(local_dir.rglob("*")):
            if path.is_file() and not path.is_symlink():
                self.write_bytes(f"{rel}/{path.relative_to(local_dir).as_posix()}".lstrip("/"), path.read_bytes())

    def publish(self, rel: str, files: Mapping[str, bytes], *, replace: bool = False) -> None:
        """Publish the directory ``rel`` with ``files`` (relative path -> content): complete or absent.

        Raises FileExistsError if ``rel`` is already there and ``replace`` is False.
        """
        parent, _, _name = rel.rpartition("/")
        staging = f"{parent}/{STAGING}" if parent else STAGING
        if self.local:
            base = self.local_path(staging)
            base.mkdir(parents=True, exist_ok=True)
            temp = Path(tempfile.mkdtemp(prefix=".incomplete-", dir=base))
            try:
                for name, data in files.items():
                    (temp / name).parent.mkdir(parents=True, exist_ok=True)
                    (temp / name).write_bytes(data)
                umask = os.umask(0)
                os.umask(umask)
                temp.chmod(0o777 & ~umask)  # mkdtemp's 0700 would make the run private
                self._rename_into(temp, rel, replace)
            except BaseException:
                shutil.rmtree(temp, ignore_errors=True)
                raise
            return
        with self._errors(rel, "publish"):
            stage = self._key(f"{staging}/{uuid.uuid4().hex}")
            self.fs.pipe({f"{stage}/{name}": bytes(data) for name, data in files.items()})
            try:
                if self.complete(rel):
                    if not replace:
                        raise FileExistsError(f"{self.url}/{rel}")
                    self.fs.rm_file(self._key(f"{rel}/{MARKER}"))  # absent from here on
                if self.fs.exists(self._key(rel)):
                    self.fs.rm(self._key(rel), recursive=True)  # a stale or half-published copy
                names = list(files)
                if names:
                    self.fs.copy([f"{stage}/{n}" for n in names], [self._key(f"{rel}/{n}") for n in names])
                marker = {"files": {n: len(files[n]) for n in names}}
                self.fs.pipe_file(self._key(f"{rel}/{MARKER}"), json.dumps(marker).encode())
            finally:
                with contextlib.suppress(Exception):
                    self.fs.rm(stage, recursive=True)

    def _rename_into(self, temp: Path, rel: str, replace: bool) -> None:
        target = self.local_path(rel)
        if replace and os.path.lexists(target):
            self.remove(rel)
        try:
            os.rename(temp, target)  # refuses a non-empty existing target: a winner is never replaced
        except OSError as exc:
            if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):  # which of the two is the platform's choice
                raise FileExistsError(errno.EEXIST, "already published", str(target)) from None
            raise

    def publish_staged(self, rel: str, staged: Path, *, replace: bool = False) -> None:
        """Publish a finished folder that already lies in the staging area beside ``rel``: one rename, no copy.

        For writers on this store's own file system (a local sweep's worker processes): ``staged``
        must be inside ``<parent of rel>/.staging`` of a local store (ValueError otherwise), so
        that the rename is atomic and what a killed publisher leaves is removed by
        :meth:`clean_staging` (hence ``staged`` itself is left there if publishing fails). Raises
        FileExistsError as :meth:`publish` does.

        Examples
        --------
        >>> import tempfile
        >>> store = Store(tempfile.mkdtemp())
        >>> staged = store.local_path(".staging/.incomplete-1/run")
        >>> staged.mkdir(parents=True)
        >>> _ = (staged / "metrics.json").write_bytes(b"{}")
        >>> store.publish_staged("run-1", staged)
        >>> store.complete("run-1"), store.listdir("run-1"), store.listdir(".staging/.incomplete-1")
        (True, ['metrics.json'], [])
        """
        parent = rel.rpartition("/")[0]
        base = self.local_path(f"{parent}/{STAGING}" if parent else STAGING).resolve() if self.local else None
        if base is None or base not in Path(staged).resolve().parents:
            raise ValueError(f"{staged}: not in the staging area of {self.url}/{rel}")
        self._rename_into(Path(staged), rel, replace)

    def publish_dir(self, rel: str, local_dir: Path, *, replace: bool = False) -> None:
        """Publish the files of the local folder ``local_dir`` as the directory ``rel`` (see :meth:`publish`)."""
        files = {p.relative_to(local_dir).as_posix(): p.read_bytes()
                 for p in sorted(local_dir.rglob("*")) if p.is_file() and not p.is_symlink()}
        self.publish(rel, files, replace=replace)

    def publish_new(self, base_name: str, local_dir: Path) -> str:
        """Publish ``local_dir`` as ``base_name`` (``-2``, ``-3``, ... if taken); return the name used."""
        for n in range(1, 1000):
            name = base_name if n == 1 else f"{base_name}-{n}"
            if self.exists(name):
                continue
            try:
                self.publish_dir(name, local_dir)
                return name
            except FileExistsError:
                continue
        raise StorageError(f"{self.what} {self.url}: no free directory name for {base_name}")

    def clean_staging(self, rel: str = "") -> None:
        """Remove what killed publishers left in ``rel/.staging`` (only the writer holding the lock calls it)."""
        staging = f"{rel}/{STAGING}" if rel else STAGING
        if self.local:
            base = self.local_path(staging)
            if base.is_dir() and not base.is_symlink():
                # half-written folders, and whole ones a local worker staged for a client that died
                for leftover in base.iterdir():
                    if leftover.is_dir() and not leftover.is_symlink():
                        shutil.rmtree(leftover, ignore_errors=True)
            return
        self.remove(staging)
