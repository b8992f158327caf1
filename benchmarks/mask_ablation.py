"""Diagnostics of the Phase-3 reliability mask on the synthetic benchmark (issue 7, "mask ablation").

    # which pixels the mask keeps, per kind of map degradation (Phase-2 poses of a run, or the GT)
    python benchmarks/mask_ablation.py overlap --run RUN_DIR [--set mask.tau=0.3] [--dump DIR]
    # Phase 3 only, from the Phase-2 poses of RUN_DIR (the run's results.jsonl)
    python benchmarks/mask_ablation.py refine --run RUN_DIR --set mask=none
    python benchmarks/mask_ablation.py refine --run RUN_DIR --set mask=none --map gt        # perfect map
    python benchmarks/mask_ablation.py refine --run RUN_DIR --set mask=none --oracle 0.2    # drop pixels the
                                                                # generator knows are degraded (badness > 0.2)
    python benchmarks/mask_ablation.py refine --run RUN_DIR --map-param colour_noise=0       # another map

Pixel kinds of ``overlap``: *floater* (floaters contribute > 15 % of the colour), *blurred* (the
surface's badness > 0.3), *good* (the rest). ``residual@gt`` is the mean per-pixel L1 between the
standardised query and the map's render at the ground-truth pose. The oracle mask is rendered at
the start pose (the Laplacian mask is fixed in image space for a level as well) or, as an upper
bound, at the ground-truth pose (``--oracle-pose gt``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import phase2_poses, print_machine, refiner_overrides  # noqa: E402

from lsgsfw.config import SyntheticUAVConfig  # noqa: E402
from lsgsfw.data.synthetic_uav import load_synthetic_uav, params_from_config  # noqa: E402
from lsgsfw.data.synthetic_uav.generate import map_badness, plan_scenes, render_degradation  # noqa: E402
from lsgsfw.eval.reprojection import displacement_px, view_surface  # noqa: E402
from lsgsfw.geometry import center_error, rotation_error_deg  # noqa: E402
from lsgsfw.imaging import scale_image_and_camera  # noqa: E402
from lsgsfw.io.ply import read_ply  # noqa: E402
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig  # noqa: E402
from lsgsfw_plugins.refine_laplacian.masks import PixelWeights  # noqa: E402
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner, standardize  # noqa: E402
from lsgsfw_plugins.renderer_torch import TorchRenderer  # noqa: E402

FLOATER_SHARE, BLURRED_BADNESS = 0.15, 0.3


def start_poses(args, queries) -> dict[str, torch.Tensor]:
    """Phase-2 poses of ``--run`` (or the ground truth without one), ``[4, 4]`` float64 per query name."""
    if not args.run:
        return {q.name: q.cam_from_world.double() for q in queries}
    return phase2_poses(args.run)


def level_scales(cfg: LaplacianRefinerConfig) -> list[float]:
    return [min(1.0, cfg.refine_scale / 2 ** (cfg.pyramid_levels - 1 - i)) for i in range(cfg.pyramid_levels)]


@torch.no_grad()
def reprojection_px(renderer, scene, camera, estimate: torch.Tensor, gt: torch.Tensor) -> float:
    """Mean image displacement (px) of the surface seen at ``gt`` when it is projected with ``estimate`` instead
    (the runs' ``reprojection_px`` is the median of the same displacements)."""
    out = renderer.render(scene, camera, gt.float())
    shape = (camera.height, camera.width)
    pixels, points = view_surface(out.depth.reshape(shape), out.alpha.reshape(shape), camera)
    return float(displacement_px(pixels, points, camera, estimate, gt).mean())


def overlap(args, dataset, degraded, renderer, queries, starts) -> None:
    refiner = LaplacianRefiner(refiner_overrides(args.set))
    scene = dataset.load_scene()
    print("query            size     kind: image share / kept by the mask / residual@gt")
    for query in queries:
        for scale in level_scales(refiner.cfg):
            image, camera = scale_image_and_camera(query.load_image(), query.camera, scale)
            with torch.no_grad():
                start = renderer.render(scene, camera, starts[query.name].float())
                at_gt = renderer.render(scene, camera, query.cam_from_world.float())
            weights = refiner.mask.select(start.rgb, start.alpha)[0].weights
            kept = weights > 0
            maps = render_degradation(degraded, renderer, camera, starts[query.name])
            valid = start.alpha >= getattr(refiner.mask.cfg, "min_alpha", 0.0)
            floater = (maps["floater"] > FLOATER_SHARE) & valid
            blurred = ~floater & (maps["badness"] > BLURRED_BADNESS) & valid
            kinds = {"floater": floater, "blurred": blurred, "good": valid & ~floater & ~blurred}
            uniform = valid.float() / valid.float().sum()
            residual = (standardize(at_gt.rgb, uniform) - standardize(image, uniform)).abs().mean(-1)  # [h, w]
            cells = [f"{k}: {float(m.float().mean()):.2f} / {float((kept & m).sum()) / max(1, int(m.sum())):.2f} / "
                     f"{float(residual[m].mean()) if m.any() else float('nan'):.3f}" for k, m in kinds.items()]
            print(f"{query.name:16s} {camera.width}x{camera.height}  " + "   ".join(cells), flush=True)
            if args.dump:
                from lsgsfw.io.images import write_image

                out = Path(args.dump)
                out.mkdir(parents=True, exist_ok=True)
                grey = lambda x: x[..., None].expand(*x.shape, 3)  # noqa: E731
                top = torch.cat([start.rgb.clamp(0, 1), image, grey((residual / 1.5).clamp(0, 1))], 1)
                bottom = torch.cat([grey(maps["badness"]), grey(maps["floater"]), start.rgb.clamp(0, 1) * kept[..., None]], 1)
                write_image(out / f"{Path(query.name).stem}_{camera.width}.png", torch.cat([top, bottom], 0).numpy())


def refine(args, dataset, degraded, renderer, queries, starts) -> None:
    refiner = LaplacianRefiner(refiner_overrides(args.set))
    map_scene = dataset.load_scene()
    scene = read_ply(dataset.metadata["synthetic_uav"]["gt_map_path"]) if args.map == "gt" else map_scene
    oracle: dict[tuple[int, int], torch.Tensor] = {}
    if args.oracle is not None:
        base = refiner.mask.select

        def with_oracle(rgb, alpha):  # the mask's weights, less the pixels the generator knows are degraded
            selected, info = base(rgb, alpha)
            weights = selected.weights * oracle[tuple(rgb.shape[:2])]
            info["oracle_fraction"] = float((weights > 0).float().mean())
            return PixelWeights(weights / weights.sum().clamp_min(1e-12)), info

        refiner.mask.select = with_oracle
    rotations, centres, pixels = [], [], []
    for query in queries:
        start = starts[query.name]
        for scale in level_scales(refiner.cfg) if args.oracle is not None else []:
            _, camera = scale_image_and_camera(query.load_image(), query.camera, scale)
            maps = render_degradation(degraded, renderer, camera, start if args.oracle_pose == "start" else query.cam_from_world.double())
            oracle[(camera.height, camera.width)] = (torch.maximum(maps["floater"], maps["badness"]) <= args.oracle).to(map_scene.dtype)
        t0 = time.perf_counter()
        result = refiner.refine(query.load_image(), query.camera, start, scene, renderer)
        gt = query.cam_from_world.double()
        rotations.append(float(rotation_error_deg(result.cam_from_world.double(), gt)))
        centres.append(float(center_error(result.cam_from_world.double(), gt)))
        pixels.append(reprojection_px(renderer, scene, query.camera, result.cam_from_world, gt))
        kept = [round(level.get("oracle_fraction", level["mask_fraction"]), 2) for level in result.diagnostics["levels"]]
        print(f"{query.name:16s} rot {rotations[-1]:.4f} deg  trans {centres[-1]:.4f} m  reproj {pixels[-1]:.3f} px  "
              f"{result.diagnostics['iterations_run']} it "
              f"({result.stop_reason})  kept {kept}  {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"median over {len(centres)}: rot {statistics.median(rotations):.4f} deg  trans {statistics.median(centres):.4f} m  "
          f"(mean trans {statistics.mean(centres):.4f} m)  reproj {statistics.median(pixels):.3f} px")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=["overlap", "refine"])
    parser.add_argument("--preset", default="small")
    parser.add_argument("--cache-dir", default=os.path.join(os.environ.get("LSGSFW_CACHE") or str(Path.home() / ".cache/lsgsfw"), "synthetic_uav"))
    parser.add_argument("--run", default="", help="run directory whose Phase-2 poses are the start poses (overlap: default GT)")
    parser.add_argument("--queries", default="challenging", choices=["challenging", "all"])
    parser.add_argument("--set", action="append", default=[], help="refiner setting key=value")
    parser.add_argument("--map", default="map", choices=["map", "gt"], help="refine: against the degraded map or the ground truth")
    parser.add_argument("--map-param", action="append", default=[],
                        help="refine: regenerate the degraded map with this generator parameter changed (key=value); "
                             "the other degradations keep their random draws")
    parser.add_argument("--oracle", type=float, default=None, help="refine: also drop pixels with floater share or badness above this")
    parser.add_argument("--oracle-pose", default="start", choices=["start", "gt"], help="refine: where the oracle mask is rendered")
    parser.add_argument("--dump", default="", help="overlap: write render / query / residual / badness / floater / mask panels here")
    args = parser.parse_args()
    if args.command == "refine" and not args.run:
        parser.error("refine needs --run (the Phase-2 poses)")
    torch.set_num_threads(1)
    print_machine()
    cfg = SyntheticUAVConfig(preset=args.preset, cache_dir=args.cache_dir)
    dataset = load_synthetic_uav(cfg)
    params = params_from_config(cfg)[1]
    degraded = plan_scenes(params).degraded
    map_badness(degraded)  # checks the layout against the dataset's map
    if len(degraded.scene) != len(dataset.load_scene()):
        raise SystemExit("the regenerated map does not match the dataset's map.ply")
    if args.map_param:
        changes = {k: type(getattr(params, k))(v) for k, v in (item.split("=", 1) for item in args.map_param)}
        degraded = plan_scenes(params.replace(**changes)).degraded
        dataset._scene = degraded.scene  # the map the refiner gets
        print("map regenerated with", changes, f"({len(degraded.scene)} Gaussians)")
    queries = [q for q in dataset.queries if args.queries == "all" or q.metadata["challenging"]]
    starts = start_poses(args, queries)
    queries = [q for q in queries if q.name in starts]
    (overlap if args.command == "overlap" else refine)(args, dataset, degraded, TorchRenderer(), queries, starts)


if __name__ == "__main__":
    main()
