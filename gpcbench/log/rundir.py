"""Run directories: naming, atomic creation, meta.json.

A run directory is written under a hidden temporary name inside ``--out`` and
renamed to its final name only when everything in it is written, so a
directory that looks complete is complete (DESIGN.md, "Run directory"). Two
processes writing to the same ``--out`` never clobber each other: the final
name gets a ``-2``, ``-3``, ... suffix when it is taken, and ``os.rename`` onto
an existing directory fails instead of replacing it.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import tempfile
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

from gpcbench._files import replacing
from gpcbench._text import printable
from gpcbench.errors import ConfigError

_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,79}")
TEMP_PREFIX = ".incomplete-"


def check_run_name(name: str) -> str:
    """Return ``name`` if it is safe as a path component, else raise ConfigError.

    Names with ``/``, ``..``, leading dots or other characters that could escape
    ``--out`` are refused.
    """
    if not isinstance(name, str) or not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise ConfigError(
            f"--name {printable(repr(name))}: use 1-80 letters, digits, '.', '_' or '-' (no '/', no '..', "
            "not starting with '.')"
        )
    return name


def utc_stamp(now: datetime | None = None) -> str:
    """UTC time as ``%Y%m%d-%H%M%S``."""
    return (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")


def utc_iso(now: datetime | None = None) -> str:
    """UTC time in ISO 8601 with a Z suffix."""
    return (now or datetime.now(UTC)).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def make_temp_dir(out: str | Path) -> Path:
    """Create ``out`` if needed and a fresh hidden temporary run directory in it."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        temp = Path(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=out))
        # mkdtemp makes the folder private (0700); a finished run is as readable as any file.
        umask = os.umask(0)
        os.umask(umask)
        temp.chmod(0o777 & ~umask)
        return temp
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create the run directory: {exc.strerror}") from None


def finalize(temp: Path, out: str | Path, base_name: str) -> Path:
    """Rename the finished temporary directory to ``out/base_name`` (``-2``, ... if taken)."""
    out = Path(out)
    for n in range(1, 1000):
        final = out / (base_name if n == 1 else f"{base_name}-{n}")
        if final.exists():
            continue
        try:
            # rename refuses a non-empty existing target: a concurrent winner is never replaced.
            os.rename(temp, final)
            return final
        except OSError:
            if final.exists():
                continue
            raise
    raise RuntimeError(f"could not find a free run directory name for {base_name} in {out}")


def git_info(cwd: str | Path | None = None) -> dict:
    """Commit and dirty flag of the git checkout holding gpcbench (or ``cwd``); nulls outside git."""
    where = Path(cwd) if cwd else Path(__file__).resolve().parent
    info: dict = {"commit": None, "dirty": None}
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5
        )
        if commit.returncode != 0:
            return info
        info["commit"] = commit.stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=where, capture_output=True, text=True, timeout=5,
        )
        info["dirty"] = bool(status.stdout.strip()) if status.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    return info


_PACKAGES = ("gpcbench", "numpy", "scipy", "control", "mcap", "matplotlib", "pydantic", "PyYAML", "typer")


def package_versions() -> dict[str, str | None]:
    """Installed versions of gpcbench and the packages its numbers depend on."""
    out: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def base_meta(*, seed: int, argv: list[str] | None, config_sha256: str, name: str, controller: str) -> dict:
    """Return the parts of meta.json known before the run starts."""
    versions = package_versions()
    return {
        "gpcbench_version": versions.get("gpcbench"),
        "name": name,
        "controller": controller,
        "git": git_info(),
        "seed": seed,
        "argv": list(argv) if argv is not None else list(sys.argv),
        "config_sha256": config_sha256,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": versions,
        "started_utc": utc_iso(),
        "finished_utc": None,
        "status": "running",
    }


def write_json(path: Path, data: dict) -> None:
    """Write JSON (indented, NaN refused) via a temporary file and rename."""
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
