"""Benchmark tool: fill in the reprojection-equivalent errors of runs recorded before they were scored.

Runs since this tool's commit score each phase's ``reprojection_px`` themselves
(``lsgsfw/eval/reprojection.py``). For an older run directory, this loads the run's dataset, map and
renderer from its ``run_config.yaml``, renders the map at each query's true pose, and writes the
median image displacement of every recorded phase into ``results.jsonl`` (atomically; records that
already have it are kept as they are). Then ``survey_family.py --no-run`` prints the family's tables
with the pixel column:

    python benchmarks/score_reprojection.py runs/family/default/*-s*
    python benchmarks/survey_family.py --out runs/family/default --split both --no-run
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import load_run  # noqa: E402

from lsgsfw.eval.records import RESULTS_FILE, load_records, write_records  # noqa: E402
from lsgsfw.eval.reprojection import phase_reprojection_px  # noqa: E402
from lsgsfw.geometry import pose_from_qvec_tvec  # noqa: E402


def score_run(run_dir: Path) -> tuple[int, list[float]]:
    """(records newly scored, final-phase errors in px of all scored records) of one run directory."""
    records = load_records(run_dir / RESULTS_FILE)
    todo = [r for r in records if r.get("gt") and any((p or {}).get("reprojection_px") is None for p in r["phases"].values())]
    if todo:
        _, dataset, scene, renderer = load_run(run_dir)
        views = {view.name: view for view in dataset.queries}
        for record in todo:
            view = views.get(record["name"])
            if view is None:
                raise ValueError(f"query {record['name']!r} is not in the run's dataset")
            poses = {phase: pose_from_qvec_tvec(entry["qvec"], entry["tvec"]) for phase, entry in record["phases"].items()}
            for phase, pixels in phase_reprojection_px(scene, renderer, view.camera, view.cam_from_world, poses).items():
                record["phases"][phase]["reprojection_px"] = pixels
        write_records(run_dir / RESULTS_FILE, records)
    final = [r["phases"][max(r["phases"], key=int)].get("reprojection_px") for r in records if r.get("phases")]
    return len(todo), [p for p in final if p is not None]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (with results.jsonl and run_config.yaml)")
    args = parser.parse_args(argv)
    for run_dir in args.runs:
        if not (run_dir / RESULTS_FILE).is_file() or not (run_dir / "run_config.yaml").is_file():
            print(f"score_reprojection: {run_dir} is not a run directory (no {RESULTS_FILE} or run_config.yaml)", file=sys.stderr)
            return 2
    torch.set_num_threads(1)
    failed = 0
    for run_dir in args.runs:  # a run that cannot be scored is named in one line; the others go on
        try:
            scored, final = score_run(run_dir)
        except (Exception, SystemExit) as error:  # noqa: BLE001 -- its results.jsonl is left as it was
            print(f"score_reprojection: {run_dir}: {type(error).__name__}: {error}", file=sys.stderr, flush=True)
            failed += 1
            continue
        median = f"{statistics.median(final):.3f} px" if final else "–"
        print(f"{run_dir}: {scored} records scored now; final phase median {median} over {len(final)}", flush=True)
    return 2 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
