"""Retrieval on the survey scene family: does a good candidate reach the top k?

For each preset and seed, every query is retrieved with each ``--rotations`` setting; a hit is
*good* when its camera centre is within ``--radius`` x the flight altitude of the query's and its
viewing direction within 30 degrees (so PnP against its render can succeed). Prints, per setting,
the share of queries with a good hit among the top-k real hits and among all hits (real +
rendered), pooled over the chosen seeds.

    python benchmarks/retrieval_family.py --split dev --rotations 0 --rotations 0,180 --rotations 0,90,180,270
    python benchmarks/retrieval_family.py --split dev --rotations 0 --rerank 0 --rerank 12 --no-augmentation
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lsgsfw.config import SyntheticUAVConfig
from lsgsfw.data.synthetic_uav import load_synthetic_uav
from lsgsfw.data.synthetic_uav.presets import DEV_SEEDS, REPORT_SEEDS, SURVEY_PRESETS
from lsgsfw.geometry import camera_center
from lsgsfw.plugin import get_registry
from lsgsfw.runtime import configure_process

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import print_machine  # noqa: E402


def viewing_direction(cam_from_world: torch.Tensor) -> torch.Tensor:
    return cam_from_world[2, :3].double()


def is_good(hit_pose: torch.Tensor, query_pose: torch.Tensor, radius: float) -> bool:
    distance = float((camera_center(hit_pose.double()) - camera_center(query_pose.double())).norm())
    angle = math.degrees(math.acos(max(-1.0, min(1.0, float(viewing_direction(hit_pose) @ viewing_direction(query_pose))))))
    return distance < radius and angle < 30.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", choices=("dev", "report"), default="dev")
    parser.add_argument("--presets", default=",".join(SURVEY_PRESETS))
    parser.add_argument("--rotations", action="append", default=None, help="comma-separated degrees; repeat for several settings")
    parser.add_argument("--rerank", action="append", type=int, default=None, help="retriever.rerank_candidates; repeat for several")
    parser.add_argument("--no-augmentation", action="store_true", help="real database views only")
    parser.add_argument("--radius", type=float, default=0.5, help="good-hit radius, in units of the flight altitude")
    parser.add_argument("--cache-dir", type=Path, default=None, help="default: $LSGSFW_CACHE or ~/.cache/lsgsfw")
    args = parser.parse_args()
    configure_process(1, "keep")
    settings = [f"{rotations}|{rerank}" for rotations in (args.rotations or ["0", "0,180", "0,90,180,270"]) for rerank in (args.rerank or [0])]
    seeds = DEV_SEEDS if args.split == "dev" else REPORT_SEEDS
    print_machine()
    registry = get_registry()
    entry = registry.get("retriever", "anyloc")
    header = "| preset | queries | " + " | ".join(f"[{s.split('|')[0]}] rerank {s.split('|')[1]}: real / all" for s in settings) + " |"
    print(header)
    print("|:--|--:|" + "--:|" * len(settings))
    totals = {s: [0, 0] for s in settings}
    count_all = 0
    for preset in args.presets.split(","):
        cells, count = [], 0
        for seed in seeds:
            cache_root = args.cache_dir or Path(os.environ.get("LSGSFW_CACHE") or Path.home() / ".cache" / "lsgsfw")
            cfg = OmegaConf.structured(SyntheticUAVConfig(preset=preset, seed=seed, cache_dir=str(cache_root / "synthetic_uav")))
            dataset = load_synthetic_uav(cfg)
            scene = dataset.load_scene()
            renderer = registry.create("renderer", OmegaConf.structured(registry.get("renderer", "torch").schema))
            altitude = SURVEY_PRESETS[preset].altitude
            for setting in settings:
                rotations, rerank = setting.split("|")
                retriever = registry.create("retriever", OmegaConf.merge(OmegaConf.structured(entry.schema), {
                    "query_rotations": [int(a) for a in rotations.split(",")], "rerank_candidates": int(rerank),
                    "db_augmentation": not args.no_augmentation}))
                retriever.build(dataset.database, scene=scene, renderer=renderer, cache_dir=Path(cfg.cache_dir).parent / "retrieval")
                for query in dataset.queries:
                    hits = retriever.retrieve(query.load_image())
                    good = [is_good(h.view.cam_from_world, query.cam_from_world, args.radius * altitude) for h in hits]
                    real = [g for g, h in zip(good, hits) if h.source == "real"]
                    totals[setting][0] += any(real)
                    totals[setting][1] += any(good)
                    cells.append((setting, any(real), any(good)))
            count += len(dataset.queries)
        count_all += count
        row = []
        for setting in settings:
            mine = [c for c in cells if c[0] == setting]
            row.append(f"{100 * sum(c[1] for c in mine) / len(mine):.0f} % / {100 * sum(c[2] for c in mine) / len(mine):.0f} %")
        print(f"| {preset} | {count} | " + " | ".join(row) + " |", flush=True)
    print(f"| **all** | {count_all} | " + " | ".join(f"{100 * totals[s][0] / count_all:.0f} % / {100 * totals[s][1] / count_all:.0f} %" for s in settings) + " |")
    return 0


if __name__ == "__main__":
    start = time.perf_counter()
    code = main()
    print(f"{time.perf_counter() - start:.0f} s")
    sys.exit(code)
