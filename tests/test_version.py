"""The version number is written once per place that needs it, and they agree."""

from __future__ import annotations

import re
from pathlib import Path

import vpbo

ROOT = Path(__file__).resolve().parents[1]


def test_version_matches_pyproject_and_changelog() -> None:
    """``vpbo.__version__``, ``pyproject.toml`` and the newest CHANGELOG entry name one version."""
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    declared = re.search(r'^version = "([^"]+)"', pyproject, flags=re.MULTILINE)
    assert declared is not None, "pyproject.toml declares no version"
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    newest = re.search(r"^## \[(\d+\.\d+\.\d+)\]", changelog, flags=re.MULTILINE)
    assert newest is not None, "CHANGELOG.md has no '## [x.y.z]' entry"
    assert declared.group(1) == vpbo.__version__ == newest.group(1)


def test_changelog_sections_in_order() -> None:
    """Versions in CHANGELOG.md run from the newest down, each listed once."""
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    versions = [tuple(int(p) for p in v.split(".")) for v in re.findall(r"^## \[(\d+\.\d+\.\d+)\]", changelog, re.M)]
    assert versions == sorted(set(versions), reverse=True)
