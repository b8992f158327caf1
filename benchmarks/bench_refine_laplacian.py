"""Benchmark: Phase-3 refinement convergence per mask (laplacian / none / authors_variance) and pyramid.

    python benchmarks/bench_refine_laplacian.py --source mock --count 20
    python benchmarks/bench_refine_laplacian.py --source city --preset small --count 4 --iterations 100
    python benchmarks/bench_refine_laplacian.py --source synthetic --preset small --count 10

Each query starts from its ground truth perturbed by ``--rot-deg`` about a random axis and by
``--center-frac`` x (distance to the scene) in a random direction. Reports rotation / centre
errors before and after (medians), iterations run and ms per iteration (one render + backward).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import make_world, print_machine, refiner_overrides  # noqa: E402

from lsgsfw.geometry import camera_center, center_error, pose_from_rotation_center, rotation_error_deg, so3_exp  # noqa: E402
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig  # noqa: E402
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner  # noqa: E402

CONFIGS = {
    "laplacian": {},
    "none": {"mask": "none"},  # the paper's full image, as rendered
    "alpha_valid": {"mask": "alpha_valid"},
    "authors_variance": {"mask": "authors_variance"},
    "laplacian_pyramid2": {"pyramid_levels": 2},
}


def perturb(gt: torch.Tensor, rot_deg: float, offset: float, rng: np.random.Generator) -> torch.Tensor:
    axis = torch.from_numpy(rng.standard_normal(3))
    R = so3_exp(axis / axis.norm() * math.radians(rot_deg)) @ gt[:3, :3]
    direction = torch.from_numpy(rng.standard_normal(3))
    center = camera_center(gt) + direction / direction.norm() * offset
    return pose_from_rotation_center(R, center)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", default="mock", choices=["mock", "city", "synthetic"])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--iterations", type=int, default=200)
    parser.add_argument("--refine-scale", type=float, default=0.5)
    parser.add_argument("--rot-deg", type=float, default=1.0)
    parser.add_argument("--center-frac", type=float, default=0.02)
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--set", action="append", default=[], help="extra refiner setting key=value for every config")
    parser.add_argument("--cache-dir", default=str(Path.home() / ".cache/lsgsfw/synthetic_uav"))
    parser.add_argument("--only-challenging", action="store_true", help="synthetic: only the queries flagged challenging")
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    print_machine()
    world = make_world(args.source, 10**6 if args.only_challenging else args.count, args.preset, args.cache_dir)
    if args.only_challenging:
        world.queries = [q for q in world.queries if q.challenging][: args.count]
    print("world:", world.description, f"({len(world.queries)} queries)")
    extra = refiner_overrides(args.set)
    names = args.configs.split(",")
    rng = np.random.default_rng(2)
    starts = []
    for query in world.queries:
        with torch.no_grad():
            depth = world.renderer.render(world.scene, query.camera, query.gt_cam_from_world.float()).depth
        distance = float(depth[depth > 0].median())
        starts.append(perturb(query.gt_cam_from_world, args.rot_deg, args.center_frac * distance, rng))
    table = {}
    for name in names:
        cfg = LaplacianRefinerConfig(iterations=args.iterations, refine_scale=args.refine_scale, **{**CONFIGS[name], **extra})
        refiner = LaplacianRefiner(cfg)
        rows = []
        for query, init in zip(world.queries, starts):
            result = refiner.refine(query.image, query.camera, init, world.scene, world.renderer)
            gt = query.gt_cam_from_world
            rows.append({
                "name": query.name, "challenging": query.challenging,
                "rot0": float(rotation_error_deg(init, gt)), "ctr0": float(center_error(init, gt)),
                "rot": float(rotation_error_deg(result.cam_from_world.double(), gt)), "ctr": float(center_error(result.cam_from_world.double(), gt)),
                "iterations": int(result.pose_history.shape[0]), "ms": result.diagnostics["ms_per_iteration"],
                "mask_fraction": result.diagnostics["levels"][-1]["mask_fraction"], "stop": result.stop_reason,
            })
            r = rows[-1]
            print(f"{name:20s} {r['name']}: rot {r['rot0']:.3f} -> {r['rot']:.4f} deg, centre {r['ctr0']:.4f} -> {r['ctr']:.4f}, "
                  f"{r['iterations']} it, {r['ms']:.1f} ms/it, mask {r['mask_fraction']:.2f}", flush=True)
        table[name] = rows
    print(f"\n{len(world.queries)} queries, start {args.rot_deg} deg / {args.center_frac} x distance, {args.iterations} iterations, "
          f"refine_scale {args.refine_scale}, extra {extra}")
    subsets = [("all", lambda r: True)]
    if any(q.challenging for q in world.queries):
        subsets.append(("challenging", lambda r: r["challenging"]))
    for subset, keep in subsets:
        print(f"[{subset}]")
        for name, rows in table.items():
            chosen = [r for r in rows if keep(r)]
            med = lambda key: statistics.median(r[key] for r in chosen)  # noqa: E731
            print(f"  {name:20s} rot {med('rot0'):.3f} -> {med('rot'):.4f} deg | centre {med('ctr0'):.4f} -> {med('ctr'):.4f} | "
                  f"{med('iterations'):.0f} it | {med('ms'):.1f} ms/it | mask {med('mask_fraction'):.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=2))


if __name__ == "__main__":
    main()
