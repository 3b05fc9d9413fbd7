"""The comments of the shipped configs cite only files that exist in the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").rglob("*.yaml"))
#: A cited path: a document by name (``gpc.md``) or anything with a folder (``configs/x.yaml``).
CITED = re.compile(r"(?<![\w/.<>-])((?:\.\.?/)?[\w.-]+(?:/[\w.-]+)+\.\w+|[\w.-]+\.(?:md|pdf|txt|rst))(?![\w/])")


def cited_paths(text: str) -> list[str]:
    """Paths cited in the comment lines of a YAML file (placeholders like ``plans/<dir>/x`` skipped)."""
    out = []
    for line in text.splitlines():
        comment = line.partition("#")[2] if "#" in line else ""
        out += [m.group(1) for m in CITED.finditer(comment)]
    return out


def test_the_pattern_finds_documents_and_paths() -> None:
    assert cited_paths("x: 1  # see gpc.md §5 and configs/paper/psd.yaml, writes trajectory.csv") == [
        "gpc.md", "configs/paper/psd.yaml"]
    assert cited_paths("#   --set trajectory={type: file, path: plans/<dir>/trajectory.csv}") == []


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_path_a_config_cites_exists(config: Path) -> None:
    for cited in cited_paths(config.read_text(encoding="utf-8")):
        candidates = [ROOT / cited, config.parent / cited]
        assert any(c.exists() for c in candidates), f"{config.relative_to(ROOT)} cites {cited}, not in the repo"
