"""Where a photo-world fit loses its held-out PSNR (issue 14 §3): coverage, colour, or few views.

For a fitted map of a photo world, each query's render at its true pose against its database-day
reference (``reference/``), split three ways:

* the whole image (raw, as ``benchmarks/fit.py`` reports it), the pixels the map covers
  (alpha > 0.5) without and with colour matching (``map_errors.colour_match``), and the
  uncovered pixels (the black background against the scene);
* the covered pixels by how many database views saw them: a pixel is lifted to 3D at the map's
  expected depth and projected into every database view; a view counts when the point falls
  inside its image and agrees with its own rendered depth within ``--depth-tolerance`` (a
  relative depth difference, so occluded points do not count).

    nice -n 19 python benchmarks/fit_heldout_errors.py RUN_DIR/map.ply --photo-world tiny:320x240 [--cache-dir DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

VIEW_BINS = ((0, 0), (1, 2), (3, 4), (5, 6), (7, 1_000_000))  # database views per covered pixel


def psnr_of(squared_errors: np.ndarray) -> float:
    """PSNR (dB, images in [0, 1]) of the mean of ``squared_errors``; nan when empty."""
    if squared_errors.size == 0:
        return float("nan")
    return float(-10.0 * np.log10(max(float(squared_errors.mean()), 1e-12)))


def lift(depth: np.ndarray, camera, cam_from_world: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``[M, 3]`` world points of the pixels where ``mask [H, W]``, at ``depth [H, W]`` (camera z;
    pixel centres at +0.5)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    z = depth[mask]
    in_camera = np.stack([(u[mask] - camera.cx) / camera.fx * z, (v[mask] - camera.cy) / camera.fy * z, z], -1)
    return (in_camera - cam_from_world[:3, 3]) @ cam_from_world[:3, :3]  # R^T (p - t)


def views_seeing(points: np.ndarray, database: list, depths: list[np.ndarray], tolerance: float) -> np.ndarray:
    """``[M]`` number of database views (with rendered ``depths [H, W]``) that see ``points [M, 3]``."""
    count = np.zeros(len(points), dtype=np.int64)
    for view, depth in zip(database, depths):
        pose, cam = view.cam_from_world.double().numpy(), view.camera
        q = points @ pose[:3, :3].T + pose[:3, 3]
        z = np.maximum(q[:, 2], 1e-6)
        u, v = cam.fx * q[:, 0] / z + cam.cx, cam.fy * q[:, 1] / z + cam.cy
        inside = (q[:, 2] > 1e-6) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        col, row = np.clip(u.astype(np.int64), 0, cam.width - 1), np.clip(v.astype(np.int64), 0, cam.height - 1)
        count += inside & (np.abs(depth[row, col] - q[:, 2]) < tolerance * q[:, 2])
    return count


@torch.no_grad()
def main() -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from fit import photo_world_config

    from lsgsfw.data import load_dataset
    from lsgsfw.data.photo_world.map_errors import MIN_ALPHA, colour_match
    from lsgsfw.io.images import read_image
    from lsgsfw.plugin import get_registry

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("map", type=Path, help="the fitted map.ply")
    parser.add_argument("--photo-world", metavar="PRESET[:WxH]", default="tiny:320x240")
    parser.add_argument("--cache-dir", default=None, help="the photo world's dataset.cache_dir")
    parser.add_argument("--depth-tolerance", type=float, default=0.05)
    args = parser.parse_args()
    torch.set_num_threads(1)

    dataset = load_dataset(photo_world_config(args.photo_world, args.cache_dir, args.map))
    registry = get_registry()
    renderer = registry.create("renderer", registry.default_config("renderer", "torch"))
    scene = dataset.load_scene()
    database = [view for view in dataset.database if view.cam_from_world is not None]
    depths = [renderer.render(scene, v.camera, v.cam_from_world.to(scene.dtype)).depth.numpy().astype(np.float64) for v in database]

    print("query            coverage  raw whole  raw covered  matched covered  uncovered  (dB)")
    rows, by_bin = [], {b: [] for b in VIEW_BINS}
    for view in dataset.queries:
        out = renderer.render(scene, view.camera, view.cam_from_world.to(scene.dtype))
        render, alpha = out.rgb.clamp(0, 1).numpy().astype(np.float64), out.alpha.numpy()
        reference = read_image(dataset.root / "reference" / Path(view.name).with_suffix(".png").name).numpy().astype(np.float64)
        covered = alpha > MIN_ALPHA
        squared = (render - reference) ** 2
        matched = (colour_match(render, reference, covered) - reference) ** 2
        row = (float(covered.mean()), psnr_of(squared), psnr_of(squared[covered]), psnr_of(matched[covered]), psnr_of(squared[~covered]))
        rows.append(row)
        print(f"{view.name:16s} {row[0]:8.4f} {row[1]:10.2f} {row[2]:12.2f} {row[3]:16.2f} {row[4]:10.2f}")
        seen = views_seeing(lift(out.depth.numpy().astype(np.float64), view.camera, view.cam_from_world.double().numpy(), covered),
                            database, depths, args.depth_tolerance)
        per_pixel = squared[covered].mean(-1)
        for low, high in VIEW_BINS:
            by_bin[(low, high)].append(per_pixel[(seen >= low) & (seen <= high)])
    means = np.nanmean(np.array(rows), 0)
    print(f"{'mean':16s} {means[0]:8.4f} {means[1]:10.2f} {means[2]:12.2f} {means[3]:16.2f} {means[4]:10.2f}")

    total = sum(sum(len(p) for p in parts) for parts in by_bin.values())
    print(f"\ncovered pixels of all {len(rows)} queries by the database views that saw them (raw, vs references):")
    for (low, high), parts in by_bin.items():
        pixels = np.concatenate(parts)
        label = f"{low}" if low == high else (f"{low}+" if high >= VIEW_BINS[-1][1] else f"{low}-{high}")
        print(f"  {label:>4s} views: {100 * len(pixels) / max(total, 1):5.1f} % of pixels, {psnr_of(pixels):6.2f} dB")


if __name__ == "__main__":
    main()
