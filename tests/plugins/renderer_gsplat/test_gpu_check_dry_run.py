"""benchmarks/gpu_check.sh --dry-run: the steps that need no GPU run, the others are listed, all in one folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
SCRIPT = ROOT / "benchmarks" / "gpu_check.sh"

pytestmark = [pytest.mark.slow, pytest.mark.ci]  # ~15 s: two Python start-ups and a config composition


def test_dry_run_composes_the_cuda_job_and_lists_the_gpu_steps(tmp_path):
    out = tmp_path / "check"
    env = dict(os.environ, PYTHON=sys.executable)
    done = subprocess.run(["bash", str(SCRIPT), "--dry-run", "--out", str(out), "--queries", "2"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    steps = dict(line.split("\t")[:2] for line in (out / "steps.tsv").read_text().splitlines())
    assert steps == {"env": "0", "install": "dry-run", "compile": "dry-run", "tests": "dry-run", "timing": "dry-run",
                     "compose": "0", "localize": "dry-run"}
    assert "cuda available" in (out / "env.txt").read_text()
    config = (out / "localize_config.yaml").read_text()
    assert "device: cuda" in config and "name: gsplat" in config and "limit: 2" in config
    # the GPU steps are printed with their commands
    assert "pipeline.device=cuda renderer=gsplat" in done.stdout
    assert "pytest -q tests/plugins/renderer_gsplat" in done.stdout
    assert "pip install -e .[gsplat]" in done.stdout or "already installed" in done.stdout


def test_an_unknown_argument_is_refused():
    done = subprocess.run(["bash", str(SCRIPT), "--gpu", "7"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "unknown argument --gpu" in done.stderr


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="checks the refusal on a machine without CUDA")
def test_without_cuda_the_full_run_stops_after_the_environment(tmp_path):
    out = tmp_path / "check"
    done = subprocess.run(["bash", str(SCRIPT), "--out", str(out)], cwd=ROOT, env=dict(os.environ, PYTHON=sys.executable),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip().startswith("gpu_check.sh: CUDA is not available"), done.stderr
    assert [line.split("\t")[0] for line in (out / "steps.tsv").read_text().splitlines()] == ["env"]  # nothing after it ran
