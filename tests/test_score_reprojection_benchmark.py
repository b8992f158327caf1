"""benchmarks/score_reprojection.py refuses a folder that is not a run in one line (its scoring is
checked end to end in tests/e2e/test_localize_tiny.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "score_reprojection.py"


def test_a_folder_without_a_run_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "results.jsonl").write_text("")  # results, but no run_config.yaml
    result = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().count("\n") == 0 and "is not a run directory" in result.stderr
