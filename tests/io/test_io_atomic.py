"""lsgsfw.io.atomic: the one write-then-rename of the framework."""

from __future__ import annotations

import json

import pytest

from lsgsfw.io.atomic import replacing, write_json_atomic, write_text_atomic


@pytest.mark.parametrize("fsync", [False, True])
def test_write_text_atomic_writes_the_text_and_leaves_no_temporary_file(tmp_path, fsync):
    path = tmp_path / "report.md"
    write_text_atomic(path, "# Title\nµ ✓\n", fsync=fsync)
    assert path.read_text(encoding="utf-8") == "# Title\nµ ✓\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]


def test_write_text_atomic_replaces_an_existing_file(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old content that is longer than the new one")
    write_json_atomic(path, {"recall": 0.5}, indent=2)
    assert json.loads(path.read_text()) == {"recall": 0.5}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_failed_write_leaves_the_existing_file_untouched(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text("kept\n")
    with pytest.raises(RuntimeError), replacing(path) as tmp:
        tmp.write_text("half a fi")
        raise RuntimeError("crash while writing")
    assert path.read_text() == "kept\n"
