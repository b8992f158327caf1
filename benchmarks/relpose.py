"""Accuracy of the `opencv` RelPose (plugin relpose_opencv) on pairs with known relative poses.

Each pair is (query image, render at a nearby database pose), as in Phase 2 of the pipeline:

* ``--source synthetic`` (default): the synthetic UAV benchmark (``--preset``); the query is the
  dataset's query photo, the reference the ``renderer_torch`` render of the (degraded) map at the
  database pose nearest the query's ground-truth centre. The ground-truth correspondence
  back-projects the query centre with the depth of the ground-truth map rendered at the query's
  true pose and projects it into the reference camera.
* ``--source mock``: renders of the mock renderer's textured plane (nadir, 40 units up) with
  random relative rotations (up to ``--max-angle-deg``) and camera offsets (up to 4 units).

Reports the median rotation error (degrees) of ``query_from_ref``, the median
centre-correspondence error (pixels), the share of low-confidence results and the median time,
over all pairs; ``--repeats`` runs the whole set several times (timing medians).

    python benchmarks/relpose.py [--source synthetic|mock] [--preset tiny|small] [--cache-dir DIR] [--pairs N]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import camera_center, rotation_angle_deg
from lsgsfw.testing.contracts.relpose import RelPosePair, ground_truth_ref_pixel, render_pair
from lsgsfw_plugins.relpose_opencv.config import OpenCVRelPoseConfig
from lsgsfw_plugins.relpose_opencv.relpose import OpenCVRelPose


def machine() -> str:
    return (
        f"{platform.platform()} | {platform.processor() or platform.machine()} | cpus={os.cpu_count()} "
        f"| torch {torch.__version__} threads={torch.get_num_threads()} | python {platform.python_version()}"
    )


def mock_pairs(count: int, max_angle_deg: float, seed: int = 0) -> list[RelPosePair]:
    generator = torch.Generator().manual_seed(seed)
    pairs = []
    for _ in range(count):
        axis = torch.nn.functional.normalize(torch.randn(3, generator=generator, dtype=torch.float64), dim=0)
        angle = torch.rand(1, generator=generator, dtype=torch.float64) * max_angle_deg
        offset = (torch.rand(3, generator=generator, dtype=torch.float64) * 2 - 1) * 4.0
        pairs.append(render_pair(axis * torch.deg2rad(angle), offset))
    return pairs


def load_synthetic(preset: str, cache_dir: Path):
    """The synthetic dataset: through ``load_synthetic_uav`` when it exists, else generated here."""
    try:
        from lsgsfw.config import SyntheticUAVConfig
        from lsgsfw.data.synthetic_uav import load_synthetic_uav

        return load_synthetic_uav(OmegaConf.structured(SyntheticUAVConfig(preset=preset, cache_dir=str(cache_dir))))
    except ImportError:
        from lsgsfw.data import load_colmap_dataset_dir
        from lsgsfw.data.synthetic_uav.generate import generate_synthetic_uav
        from lsgsfw.data.synthetic_uav.presets import preset_params

        out = cache_dir / f"{preset}-relpose-bench"
        if not (out / "map.ply").exists():
            generate_synthetic_uav(preset_params(preset), out, preset=preset)
        return load_colmap_dataset_dir(out, map_path=out / "map.ply", name="synthetic_uav")


def synthetic_pairs(preset: str, cache_dir: Path, count: int) -> list[RelPosePair]:
    from lsgsfw.io.ply import read_ply
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    dataset = load_synthetic(preset, cache_dir)
    scene = dataset.load_scene()
    gt_path = Path(dataset.root) / "gt_map.ply"
    gt_scene = read_ply(gt_path) if gt_path.exists() else scene
    renderer = TorchRenderer()
    database = [v for v in dataset.database if v.cam_from_world is not None]
    centres = torch.stack([camera_center(v.cam_from_world.double()) for v in database])
    pairs = []
    for query in [q for q in dataset.queries if q.cam_from_world is not None][:count]:
        query_from_world = query.cam_from_world.double()
        nearest = database[int((centres - camera_center(query_from_world)).norm(dim=1).argmin())]
        ref_from_world = nearest.cam_from_world.double()
        with torch.no_grad():
            reference = renderer.render(scene, nearest.camera, ref_from_world.float()).rgb.float()
            query_depth = renderer.render(gt_scene, query.camera, query_from_world.float()).depth
        pairs.append(RelPosePair(
            query.load_image().float(), query.camera, query_depth, reference, nearest.camera,
            query_from_world @ torch.linalg.inv(ref_from_world),
        ))
    print(f"synthetic {preset}: {len(pairs)} pairs (query photo, render at the nearest database pose), {len(scene)} Gaussians, "
          f"images {pairs[0].query_camera.width}x{pairs[0].query_camera.height}" if pairs else f"synthetic {preset}: no queries")
    return pairs


def evaluate(relpose, pairs: list[RelPosePair], repeats: int) -> None:
    rotation_errors, pixel_errors, gt_angles, times, low, models = [], [], [], [], 0, {}
    for repeat in range(repeats):
        for pair in pairs:
            start = time.perf_counter()
            estimate = relpose.estimate(pair.query, pair.query_camera, pair.reference, pair.reference_camera)
            times.append(time.perf_counter() - start)
            if repeat:
                continue
            R_gt = pair.query_from_ref[:3, :3]
            gt_angles.append(float(rotation_angle_deg(R_gt)))
            models[estimate.diagnostics.get("model", "?")] = models.get(estimate.diagnostics.get("model", "?"), 0) + 1
            if estimate.confidence < 0.2:  # the pipeline's default relpose_min_confidence
                low += 1
                continue
            rotation_errors.append(float(rotation_angle_deg(estimate.query_from_ref[:3, :3].double() @ R_gt.T)))
            expected = ground_truth_ref_pixel(estimate.query_pixel, pair.query_depth, pair.query_camera, pair.reference_camera, pair.query_from_ref)
            pixel_errors.append(float((estimate.ref_pixel.double() - expected).norm()))
    n = len(pairs)
    print(f"pairs: {n}; median ground-truth relative rotation {statistics.median(gt_angles):.2f} deg")
    print(f"models chosen: {models}; low confidence (< 0.2, excluded below): {low}/{n}")
    if rotation_errors:
        q = lambda xs, p: sorted(xs)[min(len(xs) - 1, int(p * len(xs)))]
        print(f"rotation error (deg):       median {statistics.median(rotation_errors):.3f}  p90 {q(rotation_errors, 0.9):.3f}  max {max(rotation_errors):.3f}")
        print(f"centre correspondence (px): median {statistics.median(pixel_errors):.2f}  p90 {q(pixel_errors, 0.9):.2f}  max {max(pixel_errors):.2f}")
    print(f"time per pair: median {1000 * statistics.median(times):.1f} ms over {len(times)} runs ({repeats} repeats)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", choices=["synthetic", "mock"], default="synthetic")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--cache-dir", type=Path, default=Path(os.environ.get("LSGSFW_CACHE", Path.home() / ".cache" / "lsgsfw")) / "synthetic_uav")
    parser.add_argument("--pairs", type=int, default=30)
    parser.add_argument("--max-angle-deg", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"machine: {machine()}")
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    if args.source == "mock":
        pairs = mock_pairs(args.pairs, args.max_angle_deg)
        print(f"mock plane: {len(pairs)} pairs, 320x240, relative rotations up to {args.max_angle_deg} deg, offsets up to 4 units at 40 units height")
    else:
        pairs = synthetic_pairs(args.preset, args.cache_dir, args.pairs)
    evaluate(OpenCVRelPose(OmegaConf.structured(OpenCVRelPoseConfig())), pairs, args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
