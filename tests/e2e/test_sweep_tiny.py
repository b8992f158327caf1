"""A CI-sized ablation sweep: 3 experiments on the tiny preset, 2 jobs in parallel with joblib."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow]


@pytest.mark.ci
def test_joblib_sweep_gives_one_row_per_job(tmp_path):
    cache = Path(os.environ.get("LSGSFW_CACHE") or tmp_path / "cache")
    env = {**os.environ, "LSGSFW_CACHE": str(cache), "OMP_NUM_THREADS": "1"}
    sweep_dir = tmp_path / "sweep"
    command = [
        sys.executable, "-m", "lsgsfw.cli", "localize", "-m", "progress=false", "dataset.preset=tiny", "query.limit=2",
        "experiment=phase1_only,phase12,no_mask", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={sweep_dir}",
    ]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, result.stderr[-4000:]
    job_dirs = sorted(p.parent for p in sweep_dir.glob("*/results.jsonl"))
    assert len(job_dirs) == 3
    report = subprocess.run([sys.executable, "-m", "lsgsfw.cli", "report", str(sweep_dir)], env=env,
                            capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr[-4000:]
    table_rows = [line for line in report.stdout.splitlines() if line.startswith("|") and "experiment=" in line]
    assert len(table_rows) == 3, report.stdout
    for label in ("phase1_only", "phase12", "no_mask"):
        assert sum(label in row for row in table_rows) == 1, (label, report.stdout)
