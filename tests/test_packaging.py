"""pyproject.toml lists every package folder, and the configs are shipped as package data."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    setuptools = project["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    found = set()
    for top, folder in setuptools["package-dir"].items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            found.add(".".join([top, *rel.parts]))
    assert found == listed, f"unlisted: {sorted(found - listed)}, missing: {sorted(listed - found)}"


def test_every_config_group_is_shipped():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = project["tool"]["setuptools"]["package-data"]["lsgsfw_conf"]
    assert "*/*.yaml" in patterns and "*.yaml" in patterns
    assert not list((ROOT / "conf").glob("*/*/*.yaml")), "nested config folders need another package-data pattern"
