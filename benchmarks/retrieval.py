"""Benchmarks of the AnyLoc retriever (plugin retrieval_anyloc).

1. search: one query against 10k database descriptors (dense_sift VLAD size 32 x 128 = 4096, and
   ViT-S VLAD size 32 x 384 = 12288), torch matmul top-k;
2. describe: dense RootSIFT + VLAD of a 320 x 240 image;
3. ``--synthetic``: Recall@1 of retrieval within (2 deg, 20 m) on the synthetic ``small``
   benchmark, dense_sift with and without database augmentation, and the mean distance from a
   query to the nearest retrieved database view.

    python benchmarks/retrieval.py [--runs 20] [--synthetic] [--preset small] [--cache-dir DIR]

Prints the machine, the command and medians of ``--runs`` runs.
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
from omegaconf import OmegaConf

from lsgsfw.geometry import camera_center, rotation_error_deg
from lsgsfw_plugins.retrieval_anyloc.config import AnyLocRetrieverConfig
from lsgsfw_plugins.retrieval_anyloc.retriever import AnyLocRetriever
from lsgsfw_plugins.retrieval_anyloc.search import DescriptorIndex


def machine() -> str:
    return (
        f"{platform.platform()} | {platform.processor() or platform.machine()} | cpus={os.cpu_count()} "
        f"| torch {torch.__version__} threads={torch.get_num_threads()} | python {platform.python_version()}"
    )


def median_ms(fn, runs: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def bench_search(runs: int) -> None:
    generator = torch.Generator().manual_seed(0)
    for dim, label in ((4096, "dense_sift VLAD 32x128"), (12288, "dinov2 vits VLAD 32x384")):
        database = torch.nn.functional.normalize(torch.randn(10_000, dim, generator=generator), dim=1)
        index = DescriptorIndex(database, "torch")
        query = torch.nn.functional.normalize(torch.randn(dim, generator=generator), dim=0)
        previous = torch.get_num_threads()
        for threads in sorted({1, previous}):
            torch.set_num_threads(threads)
            ms = median_ms(lambda: index.search(query, 3), runs)
            print(f"search 1 query vs 10k x {dim} ({label}), top-3, {threads} thread(s): median {ms:.2f} ms")
        torch.set_num_threads(previous)


def bench_describe(runs: int) -> None:
    cfg = OmegaConf.merge(OmegaConf.structured(AnyLocRetrieverConfig), {"db_augmentation": False})
    retriever = AnyLocRetriever(cfg)
    retriever.vocabulary = torch.nn.functional.normalize(torch.randn(32, 128, generator=torch.Generator().manual_seed(0)), dim=1)
    image = torch.rand(240, 320, 3, generator=torch.Generator().manual_seed(1))
    previous = torch.get_num_threads()
    for threads in sorted({1, previous}):
        torch.set_num_threads(threads)
        local_ms = median_ms(lambda: retriever.backbone.describe(image), runs)
        total_ms = median_ms(lambda: retriever.describe(image), runs)
        count = len(retriever.backbone.describe(image))
        print(f"dense_sift 320x240 ({threads} thread(s)): local descriptors {local_ms:.1f} ms ({count} x 128), + VLAD {total_ms:.1f} ms")
    torch.set_num_threads(previous)


def bench_synthetic(preset: str, cache_dir: Path) -> None:
    from lsgsfw.config import SyntheticUAVConfig
    from lsgsfw.data.synthetic_uav import load_synthetic_uav
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    dataset = load_synthetic_uav(OmegaConf.structured(SyntheticUAVConfig(preset=preset, cache_dir=str(cache_dir / "synthetic_uav"))))
    scene = dataset.load_scene()
    renderer = TorchRenderer()
    queries = [q for q in dataset.queries if q.cam_from_world is not None]
    print(f"synthetic {preset}: {len(dataset.database)} database views, {len(queries)} queries with ground truth, {len(scene)} Gaussians")
    evaluate_retrieval(dataset.database, queries, scene, renderer, cache_dir / "retrieval")


def pose_oracle(poses: list[torch.Tensor], queries) -> tuple[float, float]:
    """Best achievable retrieval: share of queries with some database pose within (2 deg, 20 m),
    and the mean distance to the nearest database centre."""
    within, nearest = 0, []
    for query in queries:
        gt = query.cam_from_world.double()
        errors = [(float((camera_center(p.double()) - camera_center(gt)).norm()), float(rotation_error_deg(p.double(), gt))) for p in poses]
        within += any(d <= 20.0 and r <= 2.0 for d, r in errors)
        nearest.append(min(d for d, _ in errors))
    return within / len(queries), statistics.mean(nearest)


def evaluate_retrieval(database, queries, scene, renderer, cache_dir: Path) -> None:
    """Recall@1 within (2 deg, 20 m) and distances to the retrieved views, without and with DB Aug."""
    from lsgsfw.geometry import pose_midpoint

    ordered = sorted(database, key=lambda v: v.name)
    real_poses = [v.cam_from_world for v in ordered]
    midpoints = [pose_midpoint(a.double(), b.double()) for a, b in zip(real_poses[:-1], real_poses[1:])]
    for label, poses in (("w/o DB Aug.", real_poses), ("with DB Aug.", real_poses + midpoints)):
        share, distance = pose_oracle(poses, queries)
        print(f"pose oracle {label}: {100 * share:.1f} % of queries have a database pose within (2 deg, 20 m); "
              f"mean distance to the nearest database centre {distance:.2f} m")
    for augmentation in (False, True):
        cfg = OmegaConf.merge(OmegaConf.structured(AnyLocRetrieverConfig), {"db_augmentation": augmentation})
        retriever = AnyLocRetriever(cfg)
        start = time.perf_counter()
        retriever.build(database, scene=scene, renderer=renderer, cache_dir=cache_dir)
        build_s = time.perf_counter() - start
        hits_ok = {"real": 0, "rendered": 0, "any": 0}
        nearest, nearest_top1, top1_distance, query_times = [], [], [], []
        for query in queries:
            image = query.load_image()
            start = time.perf_counter()
            hits = retriever.retrieve(image)
            query_times.append(time.perf_counter() - start)
            gt = query.cam_from_world.double()
            ok_any = False
            distances, top1_distances = [], []
            for hit in hits:
                pose = hit.view.cam_from_world.double()
                distance = float((camera_center(pose) - camera_center(gt)).norm())
                distances.append(distance)
                if hit.rank == 0:
                    top1_distances.append(distance)
                    ok = float(rotation_error_deg(pose, gt)) <= 2.0 and distance <= 20.0
                    hits_ok[hit.source] += ok
                    ok_any = ok_any or ok
                    if hit.source == "real":
                        top1_distance.append(distance)
            hits_ok["any"] += ok_any
            nearest.append(min(distances))
            nearest_top1.append(min(top1_distances))
        n = len(queries)
        label = "with DB Aug." if augmentation else "w/o DB Aug."
        rendered = f", rendered top-1 {100 * hits_ok['rendered'] / n:.1f} %" if augmentation else ""
        print(
            f"dense_sift {label}: Recall@1 (2 deg, 20 m) {100 * hits_ok['any'] / n:.1f} % (real top-1 "
            f"{100 * hits_ok['real'] / n:.1f} %{rendered}); mean distance query -> nearest retrieved view "
            f"{statistics.mean(nearest):.2f} m (nearest rank-0 hit {statistics.mean(nearest_top1):.2f} m, "
            f"real top-1 {statistics.mean(top1_distance):.2f} m); "
            f"database {retriever.stats['num_real']} real + {retriever.stats['num_rendered']} rendered, "
            f"build {build_s:.1f} s ({retriever.stats.get('real_descriptors')}), retrieve median {1000 * statistics.median(query_times):.0f} ms"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--synthetic", action="store_true", help="also run Recall@1 on the synthetic benchmark")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--cache-dir", type=Path, default=None, help="default: a temporary folder")
    args = parser.parse_args(argv)
    print(f"machine: {machine()}")
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    bench_search(args.runs)
    bench_describe(args.runs)
    if args.synthetic:
        if args.cache_dir is not None:
            bench_synthetic(args.preset, args.cache_dir)
        else:
            with tempfile.TemporaryDirectory() as tmp:
                bench_synthetic(args.preset, Path(tmp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
