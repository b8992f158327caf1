"""Benchmark: read/write time of an Inria 3DGS PLY (default 1M Gaussians, SH degree 3).

    python benchmarks/bench_io_ply.py [--num 1000000] [--sh-degree 3] [--repeats 3]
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

import torch

from lsgsfw.io.ply import read_ply, write_ply
from lsgsfw.testing.scenes import random_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=1_000_000)
    parser.add_argument("--sh-degree", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}")
    print("command:", " ".join([sys.executable, *sys.argv]))
    scene = random_scene(num=args.num, sh_degree=args.sh_degree)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "map.ply"
        write_times, read_times = [], []
        for _ in range(args.repeats):
            start = time.perf_counter()
            write_ply(path, scene)
            write_times.append(time.perf_counter() - start)
            start = time.perf_counter()
            loaded = read_ply(path)
            read_times.append(time.perf_counter() - start)
        size_mb = path.stat().st_size / 1e6
    assert len(loaded) == args.num
    print(f"{args.num} Gaussians, SH degree {args.sh_degree}, binary, {size_mb:.0f} MB")
    print(f"write_ply: median {statistics.median(write_times):.2f} s over {args.repeats} runs")
    print(f"read_ply:  median {statistics.median(read_times):.2f} s over {args.repeats} runs")


if __name__ == "__main__":
    main()
