"""What experiment=paper's absolute mask threshold keeps, beside the released code's block test.

    python benchmarks/mask_threshold.py --preset small --count 4

For the first ``count`` queries of ``dataset=synthetic_uav``: the share of 8x8 patches whose mean
|Laplacian| reaches the paper preset's tau (refiner.mask.tau of conf/experiment/paper.yaml), and the
share of the released code's 10x10 blocks whose Laplacian variance x 255^2 reaches 0.02, both on the
render at the query's true pose.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
import yaml

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import print_machine  # noqa: E402

from lsgsfw.config import SyntheticUAVConfig  # noqa: E402
from lsgsfw.plugin import get_registry  # noqa: E402
from lsgsfw_plugins.refine_laplacian.masks import laplacian_patch_mask  # noqa: E402
from lsgsfw_plugins.refine_laplacian.masks.authors_variance import block_grid, passing_blocks  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "conf" / "experiment" / "paper.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--count", type=int, default=4)
    args = parser.parse_args()
    print_machine()
    mask = yaml.safe_load(PAPER.read_text())["refiner"]["mask"]
    registry = get_registry()
    dataset = registry.create("dataset", {**vars(SyntheticUAVConfig(preset=args.preset)), "name": "synthetic_uav"})
    scene, renderer = dataset.load_scene(), registry.create("renderer", "torch")
    for query in dataset.queries[: args.count]:
        with torch.no_grad():
            rgb = renderer.render(scene, query.camera, query.cam_from_world.float()).rgb.clamp(0, 1)
        everything = torch.ones(rgb.shape[:2], dtype=torch.bool)
        _, info = laplacian_patch_mask(rgb, everything, 8, float(mask["tau"]), mask["tau_mode"])
        blocks = passing_blocks(rgb, block_grid(*rgb.shape[:2], 10), 0.02)
        print(f"{query.name}: paper tau {mask['tau']} keeps {info['kept_patches']}/{info['total_patches']} patches "
              f"(median score {float(info['scores'].median()):.2e}); released test passes {len(blocks)}/100 blocks")


if __name__ == "__main__":
    main()
