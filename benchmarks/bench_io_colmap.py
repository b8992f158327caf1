"""Benchmark: COLMAP binary and text model read/write (default 1000 images x 2000 2D points, 300k 3D points).

    python benchmarks/bench_io_colmap.py [--images 1000] [--points2d 2000] [--points3d 300000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from lsgsfw.io.colmap import ColmapCamera, ColmapImage, ColmapPoint3D, read_model, write_model


def synthetic_model(num_images: int, num_points2d: int, num_points3d: int):
    rng = np.random.default_rng(0)
    cameras = {1: ColmapCamera(1, "OPENCV", 1920, 1080, np.array([1500.0, 1500, 960, 540, 0.01, -0.002, 0, 0]))}
    images = {}
    for i in range(1, num_images + 1):
        q = rng.normal(size=4)
        images[i] = ColmapImage(i, q / np.linalg.norm(q), rng.normal(size=3), 1, f"img_{i:05d}.jpg",
                                rng.uniform(0, 1000, size=(num_points2d, 2)), rng.integers(-1, num_points3d, size=num_points2d))
    points = {}
    for j in range(1, num_points3d + 1):
        length = 4
        points[j] = ColmapPoint3D(j, rng.normal(size=3), np.array([1, 2, 3], np.uint8), 0.5,
                                  np.arange(length, dtype=np.int32) + 1, np.arange(length, dtype=np.int32))
    return cameras, images, points


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=1000)
    parser.add_argument("--points2d", type=int, default=2000)
    parser.add_argument("--points3d", type=int, default=300_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}")
    print("command:", " ".join([sys.executable, *sys.argv]))
    model = synthetic_model(args.images, args.points2d, args.points3d)
    print(f"model: {args.images} images x {args.points2d} 2D points, {args.points3d} 3D points (track length 4)")
    with tempfile.TemporaryDirectory() as tmp:
        for ext in (".bin", ".txt"):
            writes, reads, reads_no_points = [], [], []
            for _ in range(args.repeats):
                start = time.perf_counter()
                write_model(Path(tmp) / ext, *model, ext=ext)
                writes.append(time.perf_counter() - start)
                start = time.perf_counter()
                loaded = read_model(Path(tmp) / ext)
                reads.append(time.perf_counter() - start)
                start = time.perf_counter()
                read_model(Path(tmp) / ext, with_points3D=False)
                reads_no_points.append(time.perf_counter() - start)
            assert len(loaded[2]) == args.points3d
            print(f"{ext}: write median {statistics.median(writes):.2f} s, read median {statistics.median(reads):.2f} s, "
                  f"read without points3D median {statistics.median(reads_no_points):.2f} s ({args.repeats} runs)")


if __name__ == "__main__":
    main()
