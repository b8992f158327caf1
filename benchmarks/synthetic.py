"""Benchmark: generation time and on-disk size of the synthetic UAV presets.

    python benchmarks/synthetic.py [--presets tiny small large] [--repeats 3] [--large-repeats 1]
                                   [--out DIR] [--threads N]

Each run generates the preset from scratch into a temporary folder (no cache) with the built-in
``torch`` renderer; the stage timings are the generator's own (``synthetic_meta.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from lsgsfw.data.synthetic_uav import PRESETS, generate_synthetic_uav
from lsgsfw.data.synthetic_uav.generate import META_FILE


def folder_size(path: Path) -> dict[str, int]:
    """Bytes on disk per part of a generated dataset."""
    sizes = {"images": 0, "map.ply": 0, "gt_map.ply": 0, "sparse": 0, "meta": 0}
    for file in path.rglob("*"):
        if not file.is_file():
            continue
        rel = file.relative_to(path).parts
        key = rel[0] if rel[0] in sizes else ("meta" if file.name == META_FILE else rel[0])
        sizes[key] = sizes.get(key, 0) + file.stat().st_size
    return sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "small", "large"], choices=sorted(PRESETS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--large-repeats", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="keep the last dataset of each preset here")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"torch {torch.__version__}, {torch.get_num_threads()} threads, load average at start {load:.1f}")
    print("command:", " ".join([sys.executable, *sys.argv]))

    rows = []
    for preset in args.presets:
        params = PRESETS[preset]
        repeats = args.large_repeats if preset == "large" else args.repeats
        totals, stages, sizes, meta = [], [], {}, {}
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(tmp) / preset
                start = time.perf_counter()
                generate_synthetic_uav(params, out, preset=preset)
                totals.append(time.perf_counter() - start)
                meta = json.loads((out / META_FILE).read_text())
                stages.append(meta["timings_s"])
                sizes = folder_size(out)
                if args.out is not None:
                    keep = args.out / preset
                    shutil.rmtree(keep, ignore_errors=True)
                    shutil.copytree(out, keep)
        median_stage = {k: statistics.median(s[k] for s in stages) for k in stages[0]}
        total_mb = sum(sizes.values()) / 1e6
        rows.append((preset, repeats, statistics.median(totals), median_stage, total_mb, sizes, meta))
        print(
            f"{preset:>5}: {meta['gaussians']['gt']:>8} GT / {meta['gaussians']['map']:>8} map Gaussians, "
            f"{len(meta['frames'])} frames ({len(meta['queries'])} queries, {meta['num_challenging']} challenging), "
            f"{params.image_width}x{params.image_height}; generation median {statistics.median(totals):.1f} s over {repeats} "
            f"(scene+map {median_stage['scene_and_map']:.1f} s, render {median_stage['render']:.1f} s, write {median_stage['write']:.1f} s); "
            f"{total_mb:.1f} MB on disk (images {sizes['images'] / 1e6:.1f}, map.ply {sizes['map.ply'] / 1e6:.1f}, "
            f"gt_map.ply {sizes['gt_map.ply'] / 1e6:.1f}, sparse {sizes['sparse'] / 1e6:.2f})",
            flush=True,
        )

    print("\n| preset | GT Gaussians | frames | image | generation (median) | on disk |")
    print("|---|---|---|---|---|---|")
    for preset, repeats, total, _, total_mb, _, meta in rows:
        p = PRESETS[preset]
        print(f"| {preset} | {meta['gaussians']['gt']:,} | {len(meta['frames'])} | {p.image_width}x{p.image_height} | {total:.1f} s (n={repeats}) | {total_mb:.1f} MB |")


if __name__ == "__main__":
    main()
