"""docs/design.md describes the repository as it is: its layout paths exist, and it names every
component kind and config group (a new kind or group must be written down in the same change)."""

from __future__ import annotations

import re
from pathlib import Path

from lsgsfw.plugin import KINDS

ROOT = Path(__file__).resolve().parents[1]
DESIGN = (ROOT / "docs" / "design.md").read_text()


def layout_paths(text: str) -> list[str]:
    """First-column paths of the code block under '## Layers', joined to their parent folder."""
    block = text.split("## Layers", 1)[1].split("```", 2)[1]
    paths, parent = [], ""
    for line in block.splitlines():
        column = re.split(r"\s{2,}", line.strip(), maxsplit=1)[0]  # the description starts after 2+ spaces
        if not line.strip() or not re.search(r"[/.]", column) or " " in column.replace(", ", ""):
            continue  # a continuation line of a description
        names = [name.strip() for name in column.split(",") if name.strip()]
        if not line.startswith(" "):
            parent = names[0] if names[0].endswith("/") else ""
            paths += names
        else:
            paths += [parent + name for name in names]
    return paths


def test_every_layout_path_exists():
    paths = layout_paths(DESIGN)
    assert "lsgsfw/plugin/" in paths and "lsgsfw/cli.py" in paths  # the parser reads the block
    missing = [path for path in paths if not (ROOT / path.replace("<name>/", "")).exists()]
    assert missing == [], f"docs/design.md lists paths that do not exist: {missing}"


def test_every_kind_and_config_group_is_named():
    groups = sorted(p.name for p in (ROOT / "conf").iterdir() if p.is_dir() and not p.name.startswith("_"))
    unnamed = [name for name in [*KINDS, *groups] if not re.search(rf"\b{name}\b", DESIGN)]
    assert unnamed == [], f"docs/design.md does not mention: {unnamed}"
