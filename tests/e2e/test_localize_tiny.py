"""End to end: `lsgsfw localize` on the tiny synthetic preset, resume after SIGKILL, a small sweep."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from lsgsfw.eval.records import load_records
from tiny_benchmark import LSGSFW, localize, run_env

pytestmark = [pytest.mark.slow]


def _records(run_dir: Path) -> dict[str, dict]:
    return {r["name"]: r for r in load_records(run_dir / "results.jsonl")}


# tiny_run (the uninterrupted run all tests here compare with) and tiny_cache: tests/conftest.py


@pytest.mark.ci
def test_tiny_run_writes_the_output_contract(tiny_run):
    for name in ("results.jsonl", "estimated_poses.txt", "estimated_model/images.txt", "hloc_results.txt", "summary.json",
                 "report.md", "run_config.yaml"):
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
def test_every_phase_is_scored_in_pixels_and_the_backfill_gives_the_same(tiny_run, tmp_path, tiny_cache, monkeypatch):
    """The run scores each phase's reprojection-equivalent error; benchmarks/score_reprojection.py,
    run on a copy whose scores were taken out (a run from before them), writes the same values."""
    import shutil
    import sys

    records = _records(tiny_run)
    pixels = {(name, phase): entry["reprojection_px"] for name, r in records.items() for phase, entry in r["phases"].items()}
    assert all(value is not None and value >= 0 for value in pixels.values()), pixels
    median = lambda xs: sorted(xs)[len(xs) // 2]
    assert median([pixels[n, "3"] for n in records]) < median([pixels[n, "2"] for n in records])
    old = tmp_path / "old_run"
    shutil.copytree(tiny_run, old)
    stripped = [dict(r, phases={p: {k: v for k, v in e.items() if k != "reprojection_px"} for p, e in r["phases"].items()})
                for r in records.values()]
    from lsgsfw.eval.records import write_records

    write_records(old / "results.jsonl", stripped)
    monkeypatch.setenv("LSGSFW_CACHE", str(tiny_cache))
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from score_reprojection import score_run

    scored, final = score_run(old)
    assert scored == len(records) and len(final) == len(records)
    again = _records(old)
    for (name, phase), value in pixels.items():
        assert again[name]["phases"][phase]["reprojection_px"] == pytest.approx(value, rel=1e-5, abs=1e-6), (name, phase)
    assert score_run(old)[0] == 0  # scored records are left as they are


def _complete_lines(results: Path) -> list[str]:
    """The lines of ``results`` that hold a whole record (a kill can leave a partial last line)."""
    lines = results.read_text().splitlines() if results.exists() else []
    complete = []
    for line in lines:
        try:
            json.loads(line)
        except json.JSONDecodeError:
            continue
        complete.append(line)
    return complete


@pytest.mark.ci
def test_killed_run_resumes_to_the_same_results(tiny_run, tmp_path, tiny_cache):
    """Killed (SIGKILL) after its first query, then run again: the first two queries of the tiny run
    (query.limit does not change results: the uninterrupted tiny_run has all of them)."""
    run_dir = tmp_path / "killed"
    num_queries = 2
    args = ["dataset.preset=tiny", f"query.limit={num_queries}", f"hydra.run.dir={run_dir}"]
    process = subprocess.Popen([*LSGSFW, "localize", "progress=false", *args], env=run_env(tiny_cache),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = run_dir / "results.jsonl"
    deadline = time.time() + 600
    while time.time() < deadline and process.poll() is None:
        if results.exists() and len(results.read_text().splitlines()) >= 1:
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)
    process.wait()
    before = _complete_lines(results)
    resumed = localize(args, tiny_cache, timeout=900)
    assert resumed.returncode == 0, resumed.stderr[-4000:]
    expected = dict(list(_records(tiny_run).items())[:num_queries])  # the tiny run's queries in their order
    got = _records(run_dir)
    assert set(got) == set(expected) and len(before) < num_queries  # the resumed run had queries left to do
    after = _complete_lines(results)
    assert after[:len(before)] == before  # the queries done before the kill are kept as written ...
    assert len(after) == num_queries  # ... and not localized again (results.jsonl is append-only)
    for name, record in expected.items():
        for phase, values in record["phases"].items():
            assert got[name]["phases"][phase]["qvec"] == pytest.approx(values["qvec"], abs=1e-6)
            assert got[name]["phases"][phase]["tvec"] == pytest.approx(values["tvec"], abs=1e-5)


def test_changed_config_in_the_same_folder_is_refused(tiny_run, tiny_cache):
    result = localize(["dataset.preset=tiny", f"hydra.run.dir={tiny_run}", "refiner.mask=none"], tiny_cache, timeout=300)
    assert result.returncode != 0
    assert "different config" in (result.stderr + result.stdout)


@pytest.mark.ci
def test_an_external_colmap_folder_is_localized_and_scored(tiny_run, tmp_path, tiny_cache):
    """The tiny benchmark's folder read as an external dataset: `dataset=colmap dataset.root=DIR`."""
    from omegaconf import OmegaConf

    from lsgsfw.config import SyntheticUAVConfig
    from lsgsfw.data import load_dataset

    cfg = OmegaConf.structured(SyntheticUAVConfig(preset="tiny", cache_dir=str(tiny_cache / "synthetic_uav")))
    root = load_dataset(cfg).root  # already generated by the tiny run
    run_dir = tmp_path / "colmap"
    # 20 refinement steps (default 140): this checks the dataset reading; refinement is checked on the tiny run
    result = localize(["dataset=colmap", f"dataset.root={root}", "query.limit=2", "refiner.iterations=20",
                       f"hydra.run.dir={run_dir}"], tiny_cache, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    records = _records(run_dir)
    assert len(records) == 2
    for record in records.values():
        assert record["status"] == "ok" and record["gt"] is not None
        assert record["phases"]["3"]["center_error"] < record["phases"]["1"]["center_error"]


@pytest.mark.ci
def test_a_default_run_masks_phase_3_with_database_photos(tiny_run):
    """The run hands the dataset's database to the localizer (pipeline.refine_photos=3): the records
    name the photos Phase 3 used, and at every level their mask dropped some of the pixels they see
    (refiner.reference_mask_share=0.15 of them); the map's colours were fitted to them first
    (refiner.adapt_map_iterations=60, one photo per step) unless the check kept the map as it is."""
    records = _records(tiny_run)
    for record in records.values():
        refine = record["diagnostics"]["refine"]
        assert len(refine["references"]) == 3, refine["references"]
        dropped = [level["reference_mask_dropped"] for level in refine["levels"]]
        assert len(dropped) == 2 and all(0.0 < share <= 0.15 + 1e-6 for share in dropped), dropped
        adaptation = refine["map_adaptation"]  # the map's colours fitted to those photos first, or kept by the check
        assert adaptation["steps"] == 60 or (adaptation.get("kept_map") and adaptation["steps"] == 10), adaptation
        assert adaptation["last_loss"] < adaptation["first_loss"] or adaptation.get("kept_map"), adaptation
