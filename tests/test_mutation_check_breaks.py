"""benchmarks/mutation_check.py stays applicable: every break's text occurs exactly once in its file,
and every test it names exists (a refactoring that moved either would make the break a no-op)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from mutation_check import BREAKS  # noqa: E402


@pytest.mark.parametrize("brk", BREAKS, ids=[b.name for b in BREAKS])
def test_each_break_still_applies_and_names_existing_tests(brk):
    for path, old, _ in brk.edits:
        text = (REPO / path).read_text()
        assert text.count(old) == 1, f"{brk.name}: {old!r} occurs {text.count(old)} times in {path}"
    for node in brk.tests:
        file, _, name = node.partition("::")
        assert (REPO / file).is_file(), f"{brk.name}: no test file {file}"
        if name:
            assert f"def {name.split('[')[0]}(" in (REPO / file).read_text(), f"{brk.name}: no test {node}"
