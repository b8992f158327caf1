"""Benchmark: the refine check (``pipeline.refine_check_chi2``) applied to the recorded poses of runs.

For every query of each run directory with a Phase-2 and a Phase-3 pose, the refiner's own pose is
recovered (a recorded Phase 3 that the run's check pulled back is moved out along the same geodesic)
and checked two ways: by the run's searcher's check built at the Phase-2 pose
(``Searcher.pose_check``: for ``searcher=pnp`` the query matched with the render there, PnP solved
again) and by the check built at the refined pose itself (``pipeline.refine_check_at``). The pose is
pulled back where a check rejects it (:mod:`lsgsfw.pose_check`). One row per preset (the run
folders' ``<preset>-s<seed>`` names pooled): recall at 0.1°/0.2 m and 1°/10 m, median rotation /
centre / reprojection-equivalent error of the unchecked and both checked poses, queries changed:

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
from lsgsfw.geometry import center_error, pose_from_qvec_tvec, pose_midpoint, rotation_error_deg  # noqa: E402
from lsgsfw.plugin import get_plugin_system  # noqa: E402


def refined_before_check(record: dict, phase3: torch.Tensor, best: torch.Tensor | None) -> torch.Tensor | None:
    """The refiner's own pose of a run whose recorded Phase 3 was pulled back by the check: recorded
    since 2026-12-22 (``refine_check.refined``); in older runs, whose check was built at the Phase-2
    pose, the pull-back put it at ``kept`` on the geodesic from that check's ``best`` pose, so the
    refined pose lies at ``1 / kept``. None where it cannot be known (a pulled-back pose of a run
    between the two, checked at the refined pose without recording it)."""
    recorded = ((record.get("diagnostics") or {}).get("refine_check") or {})
    if "refined" in recorded:
        return pose_from_qvec_tvec(recorded["refined"]["qvec"], recorded["refined"]["tvec"]).double()
    kept = recorded.get("kept", 1.0)
    if best is None or not 0.0 < kept < 1.0:
        return phase3
    if recorded.get("at", "search") != "search":
        return None
    return pose_midpoint(best, phase3, 1.0 / kept)


def check_run(run_dir: Path, threshold: float) -> list[dict]:
    """Per query: errors (rot, ctr, px) of the refiner's pose (``refined``, before any check), of it
    checked at the Phase-2 pose (``at search``) and checked at its own pose (``at refined``); chi2 and
    kept share of both checks."""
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
        image = view.load_image()
        phase2, phase3 = (pose_from_qvec_tvec(phases[p]["qvec"], phases[p]["tvec"]).double() for p in ("2", "3"))
        at_search = searcher.pose_check(image, view.camera, phase2, scene, renderer)
        refined = refined_before_check(record, phase3, None if at_search is None else at_search.best)
        if refined is None:
            print(f"  {run_dir.name} {record['name']}: skipped, its refined pose was not recorded", flush=True)
            continue
        at_refined = searcher.pose_check(image, view.camera, refined, scene, renderer)
        row = {"name": record["name"]}
        poses = {"refined": refined}
        for label, check in (("at search", at_search), ("at refined", at_refined)):
            poses[label], row[f"kept {label}"], row[f"chi2 {label}"] = ((refined, 1.0, float("nan")) if check is None
                                                                      else check.pull_back(refined, threshold))
        truth = view.cam_from_world.double()
        pixels = phase_reprojection_px(scene, renderer, view.camera, truth, poses)
        for label, pose in poses.items():
            row[label] = (float(rotation_error_deg(pose, truth)), float(center_error(pose, truth)), pixels[label])
        rows.append(row)
    return rows


ARMS = ("refined", "at search", "at refined")  # no check, the check built at the Phase-2 pose, at the refined pose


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
            for arm in ARMS[1:]:
                if row[f"kept {arm}"] < 1.0:
                    print(f"  {run_dir.name} {row['name']} check {arm}: chi2 {row[f'chi2 {arm}']:.1f}, kept {row[f'kept {arm}']:.2f}: "
                          f"{row['refined'][0]:.3f}° / {row['refined'][1]:.3f} m -> {row[arm][0]:.3f}° / {row[arm][1]:.3f} m", flush=True)
    print(f"\nthreshold chi2 {args.chi2}; per preset: within 0.1°/0.2 m / within 1°/10 m | medians; " + " -> ".join(ARMS) + "\n")
    pooled: list[dict] = []
    for preset, rows in sorted(by_preset.items()) + ([("all", None)] if len(by_preset) > 1 else []):
        rows = pooled if rows is None else rows
        if preset != "all":
            pooled += rows
        changed = " ".join(str(sum(row[f"kept {arm}"] < 1.0 for row in rows)) for arm in ARMS[1:])
        print(f"{preset:24s} n={len(rows):3d} changed {changed:5s} | " + "  ->  ".join(summary(rows, arm) for arm in ARMS))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
