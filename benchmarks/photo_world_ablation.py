"""Benchmark: localization on the photo world (issue 14 §3): the fit, the phase table, the
DB-augmentation ablation and the mask ablation against the full-image baseline.

Runs, each resumable (a finished step is read back, not run again):

1. ``lsgsfw localize dataset=synthetic_uav dataset.world=photo dataset.preset=P``: the default
   pipeline; the first load generates the world and fits its map with ``lsgsfw fit``'s defaults
   (cached in the world's folder);
2. the same with ``experiment=no_db_aug`` (retrieval over the real database images only);
3. ``benchmarks/bench_phase3_from_run.py`` on run 1: Phase 3 re-run from run 1's Phase-2 poses with
   the run's refiner (``refiner/mask=laplacian``: Laplacian mask, per-channel standardisation) and
   with ``mask=none`` (the full image as rendered: no alpha mask, no standardisation).

Then prints the machine, every command, and the tables: the fit (time, iterations, Gaussians,
PSNR on its training views, held-out PSNR of the map at the query poses against the database-day
references, raw and colour-matched, and against the other-day photos), the phase table, the
DB-augmentation ablation and the mask ablation (all queries and the challenging subset).

    nice -n 19 python benchmarks/photo_world_ablation.py --out runs/photo_world [--preset small]
        [--shards 2] [--cache-dir DIR] [--skip no_db_aug]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
PHASES = (("1", "Phase 1"), ("2", "Phase 1+2"), ("3", "Phase 1+2+3"))


def world_overrides(args) -> list[str]:
    out = ["dataset=synthetic_uav", "dataset.world=photo", f"dataset.preset={args.preset}"]
    if args.cache_dir:
        out.append(f"dataset.cache_dir={args.cache_dir}")
    if args.shards > 1:
        out += [f"query.num_shards={args.shards}", "query.shard=0"]
    return out


def run_step(name: str, command: list[str], log: Path) -> None:
    """Run ``command`` (nice 19, one torch thread), its output into ``log``; fail naming the log."""
    print(f"\n[{name}] {shlex.join(command)}", flush=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    start = time.perf_counter()
    with log.open("w") as out:
        done = subprocess.run(["nice", "-n", "19", *command], stdout=out, stderr=subprocess.STDOUT, env=env)
    print(f"[{name}] {time.perf_counter() - start:.0f} s wall, exit {done.returncode}, log {log}", flush=True)
    if done.returncode != 0:
        raise SystemExit(f"{name}: failed (exit {done.returncode}); see {log}")


def localize(name: str, args, extra: list[str]) -> Path:
    run_dir = args.out / name
    if not (run_dir / "summary.json").is_file():
        command = [sys.executable, "-m", "lsgsfw.cli", "localize", "progress=false", *world_overrides(args), *extra, f"hydra.run.dir={run_dir}"]
        run_step(name, command, args.out / f"{name}.log")
    else:
        print(f"\n[{name}] done earlier: {run_dir}")
    return run_dir


def mask_ablation(run_dir: Path, args) -> str:
    out = args.out / "mask_ablation.txt"
    if not out.is_file():
        command = [sys.executable, str(HERE / "bench_phase3_from_run.py"), str(run_dir), "--variant", "", "--variant", "mask=none"]
        run_step("mask_ablation", command, out)
    return out.read_text()


def phase_table(summaries: dict[str, dict], subset: str | None = None) -> str:
    """Markdown rows ``label / phase``: recall at each threshold and median errors (``subset``: a key of the summary)."""
    first = next(iter(summaries.values()))
    thresholds = first["thresholds"]
    head = " | ".join(f"{a:g}°/{b:g}m" for a, b in thresholds)
    lines = [f"| run | phase | N | {head} | median rot (°) | median centre (m) |", "|:--|:--|--:|" + "--:|" * (len(thresholds) + 2)]
    for label, summary in summaries.items():
        part = summary[subset] if subset else summary
        scored = part["counts"]["scored"]
        for key, phase in PHASES:
            row = part["phases"].get(key)
            if row is None:
                continue
            recall = " | ".join(f"{r['recall'] * 100:.1f}" for r in row["recall"])
            lines.append(f"| {label} | {phase} | {scored} | {recall} | {row['median_rotation_error_deg']:.3f} | {row['median_center_error']:.3f} |")
    return "\n".join(lines)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(10.0 * np.log10(1.0 / max(float(np.mean((a - b) ** 2)), 1e-10)))


@torch.no_grad()
def reference_psnr(dataset, renderer) -> list[float]:
    """Raw PSNR (dB, whole image) of the map rendered at each query's pose against the query's
    database-day reference (``ROOT/reference/``): the held-out score without colour matching."""
    from lsgsfw.io.images import read_image

    scene = dataset.load_scene()
    out = []
    for view in dataset.queries:
        render = renderer.render(scene, view.camera, view.cam_from_world.to(scene.dtype)).rgb.clamp(0, 1).numpy().astype(np.float64)
        reference = read_image(dataset.root / "reference" / Path(view.name).with_suffix(".png").name).numpy().astype(np.float64)
        out.append(psnr(render, reference))
    return out


def fit_table(run_dir: Path) -> str:
    """The fit's numbers (its summary) and the map's PSNR at the query poses against the references,
    for the dataset and renderer of the run in ``run_dir``."""
    from omegaconf import OmegaConf

    from lsgsfw.data import load_dataset
    from lsgsfw.plugin import get_plugin_system

    cfg = OmegaConf.load(run_dir / "run_config.yaml")
    dataset = load_dataset(cfg.dataset)
    fit = json.loads((dataset.map_path.parent / "fit_summary.json").read_text())
    errors = json.loads(Path(dataset.metadata["synthetic_uav"]["map_errors_path"]).read_text())
    raw = reference_psnr(dataset, get_plugin_system().registry.create("renderer", cfg.renderer))
    cpu = f"{fit['train_cpu_seconds']:.0f}" if "train_cpu_seconds" in fit else "-"
    challenging = sum(r["challenging"] for r in errors["queries"].values())
    return "\n".join([
        f"map: {dataset.map_path}",
        "| iterations | Gaussians | fit wall (s) | fit CPU (s) | train views PSNR | held-out vs references, raw | colour-matched | vs other-day photos, raw | colour-matched | challenging |",
        "|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|",
        f"| {fit['iterations']} | {fit['num_gaussians']:,} | {fit['train_seconds']:.0f} | {cpu} | {fit['database']['psnr']:.2f} dB "
        f"| {np.mean(raw):.2f} dB | {errors['mean_psnr_matched']:.2f} dB | {fit['queries']['psnr']:.2f} dB | {errors['mean_photo_psnr_matched']:.2f} dB "
        f"| {challenging} of {len(errors['queries'])} |",
        f"({len(dataset.database)} database views trained, {len(dataset.queries)} query views held out, "
        f"{dataset.queries[0].camera.width}x{dataset.queries[0].camera.height}; PSNR: mean over views; colour-matched: "
        "per-channel gain and offset, over the pixels the map covers)",
    ])


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="folder of the runs and logs")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--cache-dir", default=None, help="dataset.cache_dir (default: $LSGSFW_CACHE/synthetic_uav)")
    parser.add_argument("--shards", type=int, default=1, help="localize only shard 0 of this many (every n-th query)")
    parser.add_argument("--skip", action="append", default=[], choices=("no_db_aug", "mask"), help="leave out an ablation")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"machine: {platform.platform()}, {os.cpu_count()} CPUs, torch {torch.__version__}, load {os.getloadavg()[0]:.2f}")
    print("command: python benchmarks/photo_world_ablation.py " + shlex.join(argv))

    summaries = {"default": json.loads((localize("default", args, []) / "summary.json").read_text())}
    if "no_db_aug" not in args.skip:
        summaries["no_db_aug"] = json.loads((localize("no_db_aug", args, ["experiment=no_db_aug"]) / "summary.json").read_text())
    masks = mask_ablation(args.out / "default", args) if "mask" not in args.skip else None

    print("\n## Fit\n" + fit_table(args.out / "default"))
    print("\n## Phase table (default pipeline)\n" + phase_table({"default": summaries["default"]}))
    print("\nchallenging subset:\n" + phase_table({"default": summaries["default"]}, "challenging"))
    if len(summaries) > 1:
        print("\n## DB-augmentation ablation\n" + phase_table(summaries))
        print("\nchallenging subset:\n" + phase_table(summaries, "challenging"))
    if masks is not None:
        print("\n## Mask ablation (Phase 3 from the default run's Phase-2 poses)\n" + masks)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
