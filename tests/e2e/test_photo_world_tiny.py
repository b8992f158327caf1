"""End to end on the photo world (issue 14 §3, CI): a tiny world is generated, its map fitted with
``lsgsfw fit`` on the database photos, and its queries localized with ``lsgsfw localize``.

The world and the fit are made afresh (a temporary ``dataset.cache_dir``) so the test covers the
generator and the trainer too; the retrieval model comes from ``LSGSFW_CACHE`` as in the other
end-to-end tests. The sizes are the smallest measured to keep the assertions meaningful: the tiny
preset (10 database, 5 query photos at 160x120), a fit of FIT_ITERATIONS capped at
FIT_MAX_GAUSSIANS (at 150 iterations the map is too blurred for PnP: 3 of 5 queries failed; at 200
one query's Phase 2 was 8 degrees off), all QUERY_LIMIT queries and a refinement of REFINER_ITERATIONS.
All five queries, because on a map this coarse Phase 3 settles 0.15-0.6 degrees from the truth: a
query whose Phase 2 is already closer gets no better, and with three queries the medians' ratio
rested on one query (renderer=torch and renderer=compiled differ in the last bits of their renders,
which moved two Phase-2 poses and the 3-query ratio from 0.28 to 0.89; with five: 0.12 and 0.31).
Measured on the 2 shared cores: about 75 s of CPU for the whole test (one thread throughout; 28 s on
the faster machine of 2026-12-21, where the fit with renderer=compiled, now the fit's default, took
8.5 s, reached 21.0 dB and Phase 3 / Phase 2 medians of 0.18x rotation, 0.23x centre).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lsgsfw.eval.records import load_records

pytestmark = [pytest.mark.slow, pytest.mark.ci]

LSGSFW = [sys.executable, "-m", "lsgsfw.cli"]
FIT_ITERATIONS = 300
FIT_MAX_GAUSSIANS = 6000
QUERY_LIMIT = 5
REFINER_ITERATIONS = 70
# measured held-out PSNR (see test_the_map_reaches_the_held_out_psnr) of the tiny world's map after
# 1 / 150 / 200 / 300 iterations: 17.8 / 19.8 / 20.4 / 21.0 dB (300 at the 8000 cap: 21.4)
MIN_HELD_OUT_PSNR = 20.0


def _world(cache_dir: Path) -> list[str]:
    return ["dataset=synthetic_uav", "dataset.world=photo", "dataset.preset=tiny", f"dataset.cache_dir={cache_dir}"]


def _run(args: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    result = subprocess.run([*LSGSFW, *args, "progress=false"], env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    return result


@pytest.fixture(scope="module")
def photo_run(tmp_path_factory) -> dict:
    """Generate and fit (lsgsfw fit), then localize; returns the folders."""
    base = tmp_path_factory.mktemp("photo")
    cache_dir, fit_dir, run_dir = base / "cache", base / "fit", base / "run"
    _run(["fit", *_world(cache_dir), "dataset.map_required=false", f"fit.iterations={FIT_ITERATIONS}",
          f"fit.densify.max_gaussians={FIT_MAX_GAUSSIANS}", f"hydra.run.dir={fit_dir}"])
    _run(["localize", *_world(cache_dir), f"dataset.map={fit_dir / 'map.ply'}", f"query.limit={QUERY_LIMIT}",
          f"refiner.iterations={REFINER_ITERATIONS}", f"hydra.run.dir={run_dir}"])
    return {"cache_dir": cache_dir, "fit_dir": fit_dir, "run_dir": run_dir}


def test_the_fit_trains_on_database_photos_only(photo_run):
    summary = json.loads((photo_run["fit_dir"] / "fit_summary.json").read_text())
    assert summary["iterations"] == FIT_ITERATIONS and summary["num_database_views"] == 10
    assert summary["queries"]["count"] == 5 and 0 < summary["num_gaussians"] <= FIT_MAX_GAUSSIANS


def test_the_map_reaches_the_held_out_psnr(photo_run):
    """Held out: the map at the 5 query poses against their database-day references (the light the
    map was fitted in), colour-matched, as the photo world measures it to flag challenging queries."""
    errors_files = list(photo_run["cache_dir"].glob("photo-tiny-*/map_errors/*.json"))
    assert len(errors_files) == 1, errors_files
    errors = json.loads(errors_files[0].read_text())
    assert {row["target"] for row in errors["queries"].values()} == {"reference"}
    assert errors["mean_psnr_matched"] >= MIN_HELD_OUT_PSNR, errors["mean_psnr_matched"]
    assert any(row["challenging"] for row in errors["queries"].values())


def test_queries_are_localized_and_phase3_improves_phase2(photo_run):
    records = load_records(photo_run["run_dir"] / "results.jsonl")
    assert len(records) == QUERY_LIMIT and all(r["status"] == "ok" for r in records), [r.get("error") for r in records]
    summary = json.loads((photo_run["run_dir"] / "summary.json").read_text())
    phase2, phase3 = summary["phases"]["2"], summary["phases"]["3"]
    assert phase3["median_center_error"] < 0.8 * phase2["median_center_error"], (phase2, phase3)
    assert phase3["median_rotation_error_deg"] < 0.8 * phase2["median_rotation_error_deg"], (phase2, phase3)
    final = [r["phases"]["3"] for r in records]
    assert sum(p["rotation_error_deg"] < 1.0 and p["center_error"] < 1.0 for p in final) >= QUERY_LIMIT - 1, final
