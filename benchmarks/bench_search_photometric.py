"""Benchmark: centre error of the Phase-2 photometric search (paper raw / normalised, authors' variant).

    python benchmarks/bench_search_photometric.py --source mock --count 30
    python benchmarks/bench_search_photometric.py --source city --preset small --count 6
    python benchmarks/bench_search_photometric.py --source synthetic --preset small --count 10

The anchor P is exact (the map point seen at the query's centre pixel); ``--rotation-noise-deg``
perturbs the given rotation (a relative-pose error) about a random axis. The raw form's
selection is recomputed from the same candidate losses as the normalised one.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import exact_search_problem, make_world, print_machine, summary  # noqa: E402

from lsgsfw.geometry import camera_center, so3_exp  # noqa: E402
from lsgsfw_plugins.search_photometric.config import AuthorsReprojectionSearchConfig, PhotometricSearchConfig  # noqa: E402
from lsgsfw_plugins.search_photometric.searcher import AuthorsReprojectionSearcher, PhotometricSearcher  # noqa: E402
from lsgsfw_plugins.search_photometric.selection import paper_scores  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", default="mock", choices=["mock", "city", "synthetic"])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--count", type=int, default=30)
    parser.add_argument("--search-scale", type=float, default=0.25)
    parser.add_argument("--rotation-noise-deg", type=float, default=0.0)
    parser.add_argument("--min-alpha", type=float, default=0.5, help="also run the normalised form with this min_alpha (0: skip)")
    parser.add_argument("--cache-dir", default=str(Path.home() / ".cache/lsgsfw/synthetic_uav"))
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    print_machine()
    world = make_world(args.source, args.count, args.preset, args.cache_dir)
    print("world:", world.description)
    rng = np.random.default_rng(1)
    base = PhotometricSearchConfig(search_scale=args.search_scale)
    searchers = {
        "paper_normalized": PhotometricSearcher(base),
        "authors": AuthorsReprojectionSearcher(AuthorsReprojectionSearchConfig(search_scale=args.search_scale)),
    }
    if args.min_alpha > 0:
        searchers["paper_normalized_min_alpha"] = PhotometricSearcher(PhotometricSearchConfig(search_scale=args.search_scale, min_alpha=args.min_alpha))
    errors: dict[str, list[float]] = {name: [] for name in ["paper_raw", "paper_argmin_loss", *searchers]}
    relative: dict[str, list[float]] = {name: [] for name in errors}
    seconds: dict[str, list[float]] = {name: [] for name in searchers}
    for query in world.queries:
        rotation = query.gt_cam_from_world[:3, :3]
        if args.rotation_noise_deg > 0:
            axis = torch.from_numpy(rng.standard_normal(3))
            rotation = so3_exp(axis / axis.norm() * math.radians(args.rotation_noise_deg)) @ rotation
        problem, distance = exact_search_problem(world, query, rotation)
        gt_center = camera_center(query.gt_cam_from_world)

        def record(name: str, center: torch.Tensor) -> None:
            err = float((center - gt_center).norm())
            errors[name].append(err)
            relative[name].append(err / distance)

        line = [f"{query.name}: dist {distance:7.3f} dP {problem.anchor_depth:7.3f}"]
        for name, searcher in searchers.items():
            start = time.perf_counter()
            result = searcher.search(problem, world.scene, world.renderer)
            seconds[name].append(time.perf_counter() - start)
            record(name, camera_center(result.cam_from_world.double()))
            if name == "paper_normalized":
                losses = result.candidate_losses
                raw = int(paper_scores(losses, base.alpha, base.beta, base.eps, normalize=False).argmin())
                record("paper_raw", result.candidate_centers[raw])
                record("paper_argmin_loss", result.candidate_centers[int(losses.argmin())])
        line += [f"{name} {relative[name][-1]:.3f}" for name in errors]
        print("  ".join(line), flush=True)
    print(f"\ncentre error relative to the true anchor distance, {len(world.queries)} queries, "
          f"rotation noise {args.rotation_noise_deg} deg, search_scale {args.search_scale}")
    table = {}
    for name in errors:
        rel = summary(relative[name])
        ab = summary(errors[name])
        within = float(np.mean(np.asarray(relative[name]) < 0.05))
        time_text = f"  {statistics.median(seconds[name]):.2f} s/search" if name in seconds else ""
        print(f"{name:28s} median {rel['median']:.4f} mean {rel['mean']:.4f} max {rel['max']:.4f} | abs median {ab['median']:.4f} "
              f"| <5%: {within:.2f}{time_text}")
        table[name] = {"relative": rel, "absolute": ab, "within_5pct": within,
                       "median_seconds": statistics.median(seconds[name]) if name in seconds else None}
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=2))


if __name__ == "__main__":
    main()
