"""Benchmark: Phase 3 on a large map, with and without the view culling (``refiner.view_culling``).

The map of the main job's dataset is refined against as it is and with ``--extra`` more Gaussians
(copies of its own, moved ``--offset`` metres east, outside every view: what a city-sized map adds
to a query that sees one district). Each arm refines the same query from the same perturbed start
with the dataset's database photos (map adaptation included); after one untimed refinement per arm
the arms run interleaved, ``--repeat`` times, and the medians are printed with the per-query time ratios of culling off against on::

    python benchmarks/view_culling.py --extra 1500000 --repeat 3
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from dataclasses import replace

import torch
from omegaconf import OmegaConf

from lsgsfw.config import SyntheticUAVConfig
from lsgsfw.data import load_dataset
from lsgsfw.data.synthetic_uav.presets import PRESETS
from lsgsfw.geometry import center_error, rotation_error_deg, se3_exp
from lsgsfw.map_order import map_in_order
from lsgsfw.plugin import get_plugin_system
from lsgsfw.reference_views import nearest_database_views
from lsgsfw.runtime import configure_process

FIELDS = ("means", "quats", "scales", "opacities", "sh")


def with_far_copies(scene, extra: int, offset: float, seed: int = 0):
    """``scene`` with ``extra`` of its Gaussians copied ``offset`` along +x."""
    if extra <= 0:
        return scene
    index = torch.randint(0, scene.means.shape[0], (extra,), generator=torch.Generator().manual_seed(seed))
    moved = {name: getattr(scene, name)[index] for name in FIELDS}
    moved["means"] = moved["means"] + torch.tensor([offset, 0.0, 0.0], dtype=scene.dtype)
    return replace(scene, **{name: torch.cat([getattr(scene, name), moved[name]]) for name in FIELDS})


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="small", choices=sorted(PRESETS), help="dataset.preset of synthetic_uav (the main job's: small)")
    parser.add_argument("--extra", type=int, default=1_500_000, help="Gaussians added outside every view")
    parser.add_argument("--offset", type=float, default=5000.0, help="how far east they lie (metres)")
    parser.add_argument("--queries", type=int, default=2, help="refine this many queries per repeat")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    if args.extra < 0 or args.queries < 1 or args.repeat < 1:
        parser.error("--extra must be >= 0, --queries and --repeat >= 1")
    configure_process(1, "keep")
    print(f"machine: {platform.platform()}, {os.cpu_count()} CPUs, torch {torch.__version__} ({torch.get_num_threads()} thread), "
          f"load {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print("command: python benchmarks/view_culling.py " + " ".join(argv))
    dataset = load_dataset(OmegaConf.structured(SyntheticUAVConfig(preset=args.preset)))
    base = map_in_order(dataset.load_scene(), "morton")
    large = map_in_order(with_far_copies(base, args.extra, args.offset), "morton")
    registry = get_plugin_system().registry
    renderer = registry.create("renderer", OmegaConf.create({"name": "compiled"}))
    refiners = {on: registry.create("refiner", OmegaConf.create({"name": "laplacian", "view_culling": on})) for on in (True, False)}
    maps = {"map": base, f"map + {args.extra} far": large}
    arms = [(label, on) for label in maps for on in (True, False)]
    seconds: dict[tuple[str, bool], list[float]] = {arm: [] for arm in arms}
    errors: dict[tuple[str, bool], list[tuple[float, float]]] = {arm: [] for arm in arms}
    nudge = se3_exp(torch.tensor([0.02, -0.01, 0.01, 0.004, -0.003, 0.002], dtype=torch.float64))
    warm = dataset.queries[0]  # the first refinements of a process load the kernels: untimed
    for label, on in arms:
        refiners[on].refine(warm.load_image(), warm.camera, nudge @ warm.cam_from_world.double(), maps[label], renderer,
                            references=nearest_database_views(dataset.database, warm.cam_from_world, 3))
    for _ in range(args.repeat):
        for view in dataset.queries[: args.queries]:
            start = nudge @ view.cam_from_world.double()
            references = nearest_database_views(dataset.database, start, 3)
            image = view.load_image()
            for label, on in arms:  # interleaved: the arms of one query share the machine's load
                t0 = time.perf_counter()
                result = refiners[on].refine(image, view.camera, start, maps[label], renderer, references=references)
                seconds[(label, on)].append(time.perf_counter() - t0)
                pose = result.cam_from_world.double()
                errors[(label, on)].append((float(rotation_error_deg(pose, view.cam_from_world)), float(center_error(pose, view.cam_from_world))))
    print(f"\n{args.queries} queries x {args.repeat} repeats, Phase 3 (map adaptation included), medians:")
    for label, on in arms:
        rot = statistics.median(e[0] for e in errors[(label, on)])
        ctr = statistics.median(e[1] for e in errors[(label, on)])
        print(f"  {label:28s} view_culling={str(on).lower():5s} {maps[label].means.shape[0]:8d} Gaussians | "
              f"{statistics.median(seconds[(label, on)]):.2f} s/query | {rot:.4f} deg / {ctr:.4f} m")
    for label in maps:
        ratios = [off / on for on, off in zip(seconds[(label, True)], seconds[(label, False)])]
        print(f"  {label}: culling off / on, median per-query ratio {statistics.median(ratios):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
