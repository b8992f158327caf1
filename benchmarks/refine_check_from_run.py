"""Benchmark: the refine check (``pipeline.refine_check_chi2``) applied to the recorded poses of runs.

For every query of each run directory with a Phase-2 and a Phase-3 pose, the run's searcher builds
its check at the Phase-2 pose (``Searcher.pose_check``: for ``searcher=pnp`` the query matched with
the render there, PnP solved again) and the Phase-3 pose is pulled back where the check rejects it
(:mod:`lsgsfw.pose_check`), as the pipeline does since the check exists. One row per preset (the run
folders' ``<preset>-s<seed>`` names pooled), the recorded Phase 3 against the checked one: recall at
0.1°/0.2 m and 1°/10 m, median rotation / centre / reprojection-equivalent error, queries changed:

    python benchmarks/refine_check_from_run.py runs/family/default/*-s0 runs/family/default/*-s3 [--chi2 16.8]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import load_run, print_machine  # noqa: E402

from lsgsfw.eval.family import RUN_NAME  # noqa: E402
from lsgsfw.eval.reprojection import phase_reprojection_px  # noqa: E402
from lsgsfw.geometry import center_error, pose_from_qvec_tvec, rotation_error_deg  # noqa: E402
from lsgsfw.plugin import get_plugin_system  # noqa: E402


def check_run(run_dir: Path, threshold: float) -> list[dict]:
    """Per query: errors (rot, ctr, px) of the recorded Phase 3 and of the checked pose, chi2, kept share."""
    cfg, dataset, scene, renderer = load_run(run_dir)
    searcher = get_plugin_system().registry.create("searcher", cfg.searcher)
    views = {view.name: view for view in dataset.queries}
    rows = []
    for line in (run_dir / "results.jsonl").read_text().splitlines():
        record = json.loads(line)
        phases = record.get("phases") or {}
        if "2" not in phases or "3" not in phases or record["name"] not in views:
            continue
        view = views[record["name"]]
        phase2, phase3 = (pose_from_qvec_tvec(phases[p]["qvec"], phases[p]["tvec"]).double() for p in ("2", "3"))
        check = searcher.pose_check(view.load_image(), view.camera, phase2, scene, renderer)
        checked, kept, chi2 = (phase3, 1.0, float("nan")) if check is None else check.pull_back(phase3, threshold)
        truth = view.cam_from_world.double()
        pixels = phase_reprojection_px(scene, renderer, view.camera, truth, {"recorded": phase3, "checked": checked})
        row = {"name": record["name"], "chi2": chi2, "kept": kept}
        for label, pose in (("recorded", phase3), ("checked", checked)):
            row[label] = (float(rotation_error_deg(pose, truth)), float(center_error(pose, truth)), pixels[label])
        rows.append(row)
    return rows


def summary(rows: list[dict], label: str) -> str:
    errors = [row[label] for row in rows]
    fine = sum(r < 0.1 and c < 0.2 for r, c, _ in errors)
    coarse = sum(r < 1.0 and c < 10.0 for r, c, _ in errors)
    medians = [statistics.median(e[i] for e in errors) for i in range(3)]
    return f"{fine:3d} / {coarse:3d} | {medians[0]:.3f}° / {medians[1]:.3f} m / {medians[2]:.3f} px"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--chi2", type=float, default=16.8, help="the threshold (pipeline.refine_check_chi2)")
    args = parser.parse_args(argv)
    for run_dir in args.runs:
        if not (run_dir / "results.jsonl").is_file() or not (run_dir / "run_config.yaml").is_file():
            print(f"refine_check_from_run: {run_dir} is not a run directory (no results.jsonl or run_config.yaml)", file=sys.stderr)
            return 2
    torch.set_num_threads(1)
    print_machine()
    by_preset: dict[str, list[dict]] = {}
    for run_dir in args.runs:
        match = RUN_NAME.match(run_dir.name)
        rows = check_run(run_dir, args.chi2)
        by_preset.setdefault(match["preset"] if match else run_dir.name, []).extend(rows)
        for row in rows:
            if row["kept"] < 1.0:
                print(f"  {run_dir.name} {row['name']}: chi2 {row['chi2']:.1f}, kept {row['kept']:.2f}: "
                      f"{row['recorded'][0]:.3f}° / {row['recorded'][1]:.3f} m -> {row['checked'][0]:.3f}° / {row['checked'][1]:.3f} m", flush=True)
    print(f"\nthreshold chi2 {args.chi2}; per preset: within 0.1°/0.2 m / within 1°/10 m | medians, recorded Phase 3 -> checked\n")
    pooled: list[dict] = []
    for preset, rows in sorted(by_preset.items()):
        pooled += rows
        changed = sum(row["kept"] < 1.0 for row in rows)
        print(f"{preset:24s} n={len(rows):3d} changed {changed:2d} | {summary(rows, 'recorded')}  ->  {summary(rows, 'checked')}")
    if len(by_preset) > 1:
        print(f"{'all':24s} n={len(pooled):3d} changed {sum(r['kept'] < 1.0 for r in pooled):2d} | "
              f"{summary(pooled, 'recorded')}  ->  {summary(pooled, 'checked')}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
