"""End to end: `lsgsfw localize` on the tiny synthetic preset, resume after SIGKILL, a small sweep."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lsgsfw.eval.records import load_records

pytestmark = [pytest.mark.slow]

LSGSFW = [sys.executable, "-m", "lsgsfw.cli"]


def _env(cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["LSGSFW_CACHE"] = str(cache)
    env.setdefault("OMP_NUM_THREADS", "2")
    return env


def _localize(args: list[str], cache: Path, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([*LSGSFW, "localize", "progress=false", *args], env=_env(cache), capture_output=True, text=True, **kwargs)


def _records(run_dir: Path) -> dict[str, dict]:
    return {r["name"]: r for r in load_records(run_dir / "results.jsonl")}


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return Path(os.environ.get("LSGSFW_CACHE") or tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, cache) -> Path:
    run_dir = tmp_path_factory.mktemp("run") / "tiny"
    result = _localize(["dataset.preset=tiny", f"hydra.run.dir={run_dir}"], cache, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    return run_dir


@pytest.mark.ci
def test_tiny_run_writes_the_output_contract(tiny_run):
    for name in ("results.jsonl", "estimated_poses.txt", "summary.json", "report.md", "run_config.yaml"):
        assert (tiny_run / name).exists(), name
    records = _records(tiny_run)
    assert records and all(r["status"] == "ok" for r in records.values()), [r["error"] for r in records.values()]
    summary = json.loads((tiny_run / "summary.json").read_text())
    assert "Phase" in (tiny_run / "report.md").read_text()
    estimated = [l for l in (tiny_run / "estimated_poses.txt").read_text().splitlines() if l and not l.startswith("#")]
    assert len(estimated) == len(records)
    assert summary


@pytest.mark.ci
def test_tiny_run_localizes_and_refinement_helps(tiny_run):
    records = list(_records(tiny_run).values())
    final = [r["phases"]["3"] for r in records]
    # loose threshold: most queries within 1 deg and 1 m of the ground truth
    passed = [p for p in final if p["rotation_error_deg"] < 1.0 and p["center_error"] < 1.0]
    assert len(passed) >= 0.7 * len(records), final
    median = lambda xs: sorted(xs)[len(xs) // 2]
    phase2 = median([r["phases"]["2"]["center_error"] for r in records])
    phase3 = median([r["phases"]["3"]["center_error"] for r in records])
    assert phase3 < phase2


@pytest.mark.ci
def test_killed_run_resumes_to_the_same_results(tiny_run, tmp_path, cache):
    run_dir = tmp_path / "killed"
    args = ["dataset.preset=tiny", f"hydra.run.dir={run_dir}"]
    process = subprocess.Popen([*LSGSFW, "localize", "progress=false", *args], env=_env(cache),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = run_dir / "results.jsonl"
    deadline = time.time() + 600
    while time.time() < deadline and process.poll() is None:
        if results.exists() and len(results.read_text().splitlines()) >= 1:
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)
    process.wait()
    partial = len(results.read_text().splitlines()) if results.exists() else 0
    resumed = _localize(args, cache, timeout=900)
    assert resumed.returncode == 0, resumed.stderr[-4000:]
    expected, got = _records(tiny_run), _records(run_dir)
    assert set(got) == set(expected) and partial < len(expected) + 1
    for name, record in expected.items():
        for phase, values in record["phases"].items():
            assert got[name]["phases"][phase]["qvec"] == pytest.approx(values["qvec"], abs=1e-6)
            assert got[name]["phases"][phase]["tvec"] == pytest.approx(values["tvec"], abs=1e-5)


def test_changed_config_in_the_same_folder_is_refused(tiny_run, cache):
    result = _localize(["dataset.preset=tiny", f"hydra.run.dir={tiny_run}", "refiner.mask=none"], cache, timeout=300)
    assert result.returncode != 0
    assert "different config" in (result.stderr + result.stdout)
