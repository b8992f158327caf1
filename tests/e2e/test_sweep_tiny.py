"""CI-sized multiruns on the tiny preset: a joblib ablation sweep, and submitit_local shards."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow]


def _sweep_and_report(tmp_path: Path, name: str, overrides: list[str], expected_jobs: int) -> str:
    """Run `lsgsfw localize -m` on the tiny preset, check the job folders, return `lsgsfw report`'s stdout."""
    cache = Path(os.environ.get("LSGSFW_CACHE") or tmp_path / "cache")
    env = {**os.environ, "LSGSFW_CACHE": str(cache), "OMP_NUM_THREADS": "1"}
    sweep_dir = tmp_path / name
    command = [sys.executable, "-m", "lsgsfw.cli", "localize", "-m", "progress=false", "dataset.preset=tiny",
               *overrides, f"hydra.sweep.dir={sweep_dir}"]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, result.stderr[-4000:]
    assert len(list(sweep_dir.glob("*/results.jsonl"))) == expected_jobs
    report = subprocess.run([sys.executable, "-m", "lsgsfw.cli", "report", str(sweep_dir)], env=env,
                            capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr[-4000:]
    return report.stdout


@pytest.mark.ci
def test_joblib_sweep_gives_one_row_per_job(tmp_path):
    # one query, 20 refinement steps: the jobs only have to give their rows
    stdout = _sweep_and_report(tmp_path, "sweep", ["query.limit=1", "refiner.iterations=20",
                                                   "experiment=phase1_only,phase12,no_mask",
                                                   "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], expected_jobs=3)
    table_rows = [line for line in stdout.splitlines() if line.startswith("|") and "experiment=" in line]
    assert len(table_rows) == 3, stdout
    for label in ("phase1_only", "phase12", "no_mask"):
        assert sum(label in row for row in table_rows) == 1, (label, stdout)


def test_submitit_local_launcher_and_shards_merge(tmp_path):
    stdout = _sweep_and_report(tmp_path, "shards", ["pipeline.phases=1", "query.num_shards=2", "query.shard=0,1",
                                                    "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=20"],
                               expected_jobs=2)
    # the two shards merge into one run: the single-run tables cover all 5 tiny queries
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in stdout.splitlines()
            if line.startswith("|") and not set(line) <= set("|-: ")]
    header = next(i for i, row in enumerate(rows) if row[-1] == "N")
    assert rows[header + 1][0] == "Phase 1" and rows[header + 1][-1] == "5", stdout
    assert "Phase 1+2" not in stdout
