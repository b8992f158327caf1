"""benchmarks/score_reprojection.py refuses a folder that is not a run, and names a run it cannot
score, in one line each (its scoring is checked end to end in tests/e2e/test_localize_tiny.py)."""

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


def test_a_run_whose_dataset_cannot_be_loaded_is_named_and_its_results_kept(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run_config.yaml").write_text("dataset:\n  name: colmap\n  root: /nonexistent/capture\nrenderer:\n  name: compiled\n")
    line = '{"name":"q.png","status":"ok","phases":{"3":{"qvec":[1,0,0,0],"tvec":[0,0,0]}},"gt":{"qvec":[1,0,0,0],"tvec":[0,0,0]}}\n'
    (run / "results.jsonl").write_text(line)
    result = subprocess.run([sys.executable, str(SCRIPT), str(run)], capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().count("\n") == 0 and str(run) in result.stderr, result.stderr
    assert (run / "results.jsonl").read_text() == line


def test_the_refine_check_benchmark_refuses_a_folder_without_a_run_in_one_line(tmp_path):
    script = SCRIPT.parent / "refine_check_from_run.py"
    result = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 2 and result.stderr.strip().count("\n") == 0 and "is not a run directory" in result.stderr
