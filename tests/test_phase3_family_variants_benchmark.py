"""benchmarks/phase3_family_variants.py: it must look at one split's seeds only (a dev choice that read
the report seeds would not be one), and say in one line what is wrong with its arguments."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
from phase3_family_variants import family_runs  # noqa: E402

from lsgsfw.data.synthetic_uav.presets import DEV_SEEDS, REPORT_SEEDS  # noqa: E402


def test_only_the_splits_seeds_with_results_are_taken(tmp_path):
    for name in ("survey_hills-s0", "survey_hills-s1", "survey_orbit-s3", "survey_orbit-s2", "notes", "survey_city_low-s4"):
        (tmp_path / name).mkdir()
        if name != "survey_city_low-s4":  # a run that never finished
            (tmp_path / name / "results.jsonl").write_text("")
    assert [(p, r.name) for p, r in family_runs(tmp_path, DEV_SEEDS)] == [("survey_hills", "survey_hills-s0"), ("survey_orbit", "survey_orbit-s3")]
    assert [r.name for _, r in family_runs(tmp_path, REPORT_SEEDS)] == ["survey_hills-s1", "survey_orbit-s2"]


def test_a_missing_directory_or_an_empty_split_is_one_line_and_exit_2(tmp_path):
    script = str(BENCHMARKS / "phase3_family_variants.py")
    missing = subprocess.run([sys.executable, script, str(tmp_path / "nothing")], capture_output=True, text=True)
    assert missing.returncode == 2 and missing.stderr.strip().count("\n") == 0 and "is not a directory" in missing.stderr
    empty = subprocess.run([sys.executable, script, str(tmp_path), "--split", "report"], capture_output=True, text=True)
    assert empty.returncode == 2 and "no report runs" in empty.stderr
