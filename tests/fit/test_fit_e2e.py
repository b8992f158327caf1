"""End to end: `lsgsfw fit` as a subprocess on a COLMAP capture without a map, killed with SIGKILL
after its first checkpoint and run again: it resumes from the checkpoint and finishes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lsgsfw.io.ply import read_ply

from fit_scenes import write_colmap_capture

pytestmark = [pytest.mark.slow]


def test_fit_cli_survives_kill_9(tmp_path):
    capture = write_colmap_capture(tmp_path / "capture")
    out = tmp_path / "out"
    env = dict(os.environ, LSGSFW_CACHE=str(tmp_path / "cache"))
    command = [sys.executable, "-m", "lsgsfw", "fit", "dataset=colmap", f"dataset.root={capture}", f"hydra.run.dir={out}",
               "progress=false", "fit.iterations=400", "fit.checkpoint_every=20", "fit.sh_degree=1",
               "fit.densify.start=10", "fit.densify.every=10"]
    checkpoint = out / "checkpoints" / "checkpoint.pt"
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 600
    while not checkpoint.exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert process.poll() is None, process.communicate()
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert not (out / "map.ply").exists()

    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert "resuming from" in done.stdout + done.stderr
    assert done.stdout.strip().splitlines()[-1] == str(out / "map.ply")
    summary = json.loads((out / "fit_summary.json").read_text())
    assert summary["iterations"] == 400 and len(read_ply(out / "map.ply")) == summary["num_gaussians"]
    assert summary["queries"]["psnr"] > 20.0
