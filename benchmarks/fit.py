"""Benchmark of ``lsgsfw fit`` (issue 14 §3): ~40 database views at 320x240 on one core.

Until the photo world exists, the capture is a stand-in: the ``small`` synthetic_uav flight with
``--frames`` frames, every frame rendered *clean* (no query photometry) from the ground-truth map
by renderer=torch, written as a COLMAP folder (images/, sparse/0 with the generator's 5000 sparse
points) without a map. Names sorted, every third frame is a held-out query (never trained on).
The fit runs as the CLI does (``python -m lsgsfw fit dataset=colmap ...``, one torch thread) and
the script prints wall time, training time, iterations, Gaussian count and held-out PSNR / SSIM.

    nice -n 19 python benchmarks/fit.py [--frames 60] [--iterations N] [--strategy adc] [FIT OVERRIDES...]

With ``--photo-world PRESET[:WxH]`` the capture is that photo world instead (its database photos
trained, its queries held out), and the held-out PSNR is also given against each query's
database-day reference (``reference/``), raw and colour-matched (the photo world's map errors).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import torch

from lsgsfw.fit.config import FitOptions


def build_capture(folder: Path, frames: int) -> Path:
    """Render the stand-in capture into ``folder`` (reused when it is complete)."""
    from lsgsfw.config import SyntheticUAVConfig
    from lsgsfw.data.synthetic_uav import load_synthetic_uav
    from lsgsfw.io.colmap import read_model, write_model
    from lsgsfw.io.images import write_image
    from lsgsfw.io.ply import read_ply
    from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer

    done = folder / "capture.json"
    if done.is_file():
        return folder
    dataset = load_synthetic_uav(SyntheticUAVConfig(preset="small", num_frames=frames))
    gt = read_ply(dataset.metadata["synthetic_uav"]["gt_map_path"])
    renderer = TorchRenderer()
    (folder / "images").mkdir(parents=True, exist_ok=True)
    with torch.no_grad():
        for view in dataset.database + dataset.queries:
            image = renderer.render(gt, view.camera, view.cam_from_world.float()).rgb.clamp(0, 1)
            write_image(folder / "images" / Path(view.name).with_suffix(".png").name, image)
    cameras, images, points = read_model(Path(dataset.metadata["model_dir"]))
    for image in images.values():
        image.name = Path(image.name).with_suffix(".png").name
    write_model(folder / "sparse" / "0", cameras, images, points, ext=".bin")
    done.write_text(json.dumps({"source": str(dataset.root), "frames": frames, "gt_gaussians": len(gt)}))
    return folder


def photo_world_config(spec: str, cache_dir: str | None, map_path: Path | None = None):
    """The SyntheticUAVConfig of ``PRESET[:WxH]`` with world=photo (no map needed unless ``map_path``)."""
    from omegaconf import OmegaConf

    from lsgsfw.config import SyntheticUAVConfig

    preset, _, size = spec.partition(":")
    cfg = OmegaConf.structured(SyntheticUAVConfig(preset=preset, world="photo", map_required=map_path is not None))
    if size:
        cfg.image_width, cfg.image_height = (int(x) for x in size.lower().split("x"))
    if cache_dir:
        cfg.cache_dir = cache_dir
    if map_path is not None:
        cfg.map = str(map_path)
    return cfg


def photo_world_scores(spec: str, cache_dir: str | None, map_path: Path) -> dict:
    """Held-out PSNR of ``map_path`` against the photo world's database-day references."""
    from photo_world_ablation import reference_psnr

    from lsgsfw.data import load_dataset
    from lsgsfw.plugin import get_registry

    dataset = load_dataset(photo_world_config(spec, cache_dir, map_path))
    registry = get_registry()
    raw = reference_psnr(dataset, registry.create("renderer", registry.default_config("renderer", "torch")))
    meta = dataset.metadata["synthetic_uav"]
    return {"held_out_psnr_vs_reference_raw": round(sum(raw) / len(raw), 3), "held_out_psnr_vs_reference_matched": meta["map_psnr_matched"],
            "held_out_psnr_vs_photo_matched": meta["map_photo_psnr_matched"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="flight frames; a third are held out")
    parser.add_argument("--iterations", type=int, default=FitOptions().iterations, help="default: lsgsfw fit's")
    parser.add_argument("--strategy", default="adc", choices=("adc", "mcmc", "none"))
    parser.add_argument("--work", type=Path, default=Path("outputs/bench_fit"))
    parser.add_argument("--tag", default="", help="suffix of the run folder")
    parser.add_argument("--photo-world", metavar="PRESET[:WxH]", default=None, help="fit this photo world instead of the stand-in")
    parser.add_argument("--cache-dir", default=None, help="the photo world's dataset.cache_dir")
    parser.add_argument("overrides", nargs="*", help="more lsgsfw fit overrides (fit.sh_degree=1 ...)")
    args = parser.parse_args()

    if args.photo_world:
        from lsgsfw.data import load_dataset

        capture = load_dataset(photo_world_config(args.photo_world, args.cache_dir)).root  # generated once, cached
        run_dir = args.work / f"photo_{args.photo_world.replace(':', '_')}_{args.strategy}_{args.iterations}{args.tag}"
    else:
        capture = build_capture(args.work / f"capture_small_{args.frames}", args.frames)
        run_dir = args.work / f"run_{args.strategy}_{args.iterations}{args.tag}"
    command = [sys.executable, "-m", "lsgsfw", "fit", "dataset=colmap", f"dataset.root={capture.absolute()}",
               f"hydra.run.dir={run_dir.absolute()}", f"fit.iterations={args.iterations}",
               f"fit.densify.strategy={args.strategy}", "num_threads=1", "progress=false", *args.overrides]
    start = time.perf_counter()
    subprocess.run(command, check=True)
    wall = time.perf_counter() - start
    summary = json.loads((run_dir / "fit_summary.json").read_text())
    views = summary["num_database_views"]
    scores = photo_world_scores(args.photo_world, args.cache_dir, run_dir / "map.ply") if args.photo_world else {}
    print(json.dumps({
        "capture": str(capture), "train_views": views, "held_out": summary["queries"]["count"],
        "strategy": args.strategy, "overrides": args.overrides, "iterations": summary["iterations"],
        "gaussians": summary["num_gaussians"], "wall_seconds": round(wall, 1), "train_seconds": summary["train_seconds"], "train_cpu_seconds": summary["train_cpu_seconds"],
        "held_out_psnr": summary["queries"]["psnr"], "held_out_ssim": summary["queries"]["ssim"],
        "train_psnr": summary["database"]["psnr"], "densify_counts": summary["densify_counts"], **scores,
    }, indent=1))


if __name__ == "__main__":
    main()
