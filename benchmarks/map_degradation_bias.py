"""Benchmark: which map degradation moves Phase 3's minimum away from the truth.

Refines every n-th query of a survey scene from its **true** pose (a refiner that leaves the truth
shows a biased objective, not a search problem) against maps that each carry one of the generator's
degradations (``lsgsfw/data/synthetic_uav/degrade.py``) and nothing else, beside the ground-truth map
and the dataset's own map (all of them together):

    python benchmarks/map_degradation_bias.py --preset survey_city_low --seed 0 [--every 2] [--surface-roughness 0] [-- refiner overrides]

Prints the machine, the command and, per map, the median rotation / centre error at the end of the
refinement and the recall at (0.1 deg, 0.2 m). The maps are rebuilt in memory from the preset (the
flight, layout and bad-region placement are those of the dataset, only the degradation differs).
``--surface-roughness`` builds the world (the photos, the maps) with another roughness: 0 is the
world of coplanar splats the generator drew before it had one.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from omegaconf import OmegaConf

from lsgsfw.config import SyntheticUAVConfig
from lsgsfw.data import load_dataset
from lsgsfw.data.synthetic_uav.generate import plan_scenes
from lsgsfw.data.synthetic_uav.presets import SURVEY_PRESETS, preset_params
from lsgsfw.geometry import center_error, rotation_error_deg
from lsgsfw.plugin import get_plugin_system
from lsgsfw.runtime import configure_process

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import print_machine, refiner_overrides  # noqa: E402

#: the generator's degradation parameters at their "off" values
NO_DEGRADATION = dict(drop_fraction=0.0, num_bad_regions=0, bad_region_drop=0.0, blur_scale_factor=1.0, blur_opacity_factor=1.0,
                      blur_colour_mix=0.0, floater_fraction=0.0, colour_noise=0.0, position_noise=0.0)
#: each degradation: the parameters it switches back to the preset's values
DEGRADATIONS = {
    "missing Gaussians": ("drop_fraction",),
    "bad regions (blur, holes)": ("num_bad_regions", "bad_region_drop", "blur_scale_factor", "blur_opacity_factor", "blur_colour_mix"),
    "floaters": ("num_bad_regions", "floater_fraction"),  # placed mostly over the bad regions' centres
    "colour noise": ("colour_noise",),
    "position noise": ("position_noise",),
}


def degraded_maps(preset: str, seed: int, **world: float) -> dict[str, object]:
    """Map name -> GaussianScene: the ground truth, one map per degradation, and all of them;
    ``world``: parameters of the world (e.g. ``surface_roughness``) for all of them."""
    full = preset_params(preset, seed=seed, **world)
    maps = {"ground truth": plan_scenes(preset_params(preset, seed=seed, **world, **NO_DEGRADATION)).city.scene}
    for name, keys in DEGRADATIONS.items():
        params = preset_params(preset, seed=seed, **world, **{**NO_DEGRADATION, **{key: getattr(full, key) for key in keys}})
        maps[name] = plan_scenes(params).degraded.scene
    maps["all (the dataset's map)"] = plan_scenes(full).degraded.scene
    return maps


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="survey_city_low", choices=sorted(SURVEY_PRESETS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=2, help="refine every n-th query")
    parser.add_argument("--surface-roughness", type=float, default=None, help="the world's roughness in Gaussian spacings (default: the preset's)")
    parser.add_argument("overrides", nargs="*", help="refiner overrides, e.g. lr=0.01 (after --)")
    args = parser.parse_args(argv)
    if args.surface_roughness is not None and args.surface_roughness < 0:
        parser.error(f"--surface-roughness must be >= 0, got {args.surface_roughness}")
    configure_process(1, "keep")
    print_machine()

    world = {} if args.surface_roughness is None else {"surface_roughness": args.surface_roughness}
    dataset = load_dataset(OmegaConf.structured(SyntheticUAVConfig(preset=args.preset, seed=args.seed, **world)))
    registry = get_plugin_system().registry
    renderer = registry.create("renderer", OmegaConf.create({"name": "compiled"}))
    refiner = registry.create("refiner", OmegaConf.merge(OmegaConf.create({"name": "laplacian"}),
                                                          OmegaConf.create(refiner_overrides(args.overrides))))
    queries = sorted(dataset.queries, key=lambda view: view.name)[:: args.every]
    roughness = preset_params(args.preset, seed=args.seed, **world).surface_roughness
    print(f"{args.preset} seed {args.seed} (surface roughness {roughness} x the spacing): {len(queries)} queries, refined from the true pose")
    print(f"{'map':28s} {'median rot (deg)':>16s} {'median centre (m)':>17s} {'@(0.1 deg, 0.2 m)':>18s}")
    for name, scene in degraded_maps(args.preset, args.seed, **world).items():
        errors = []
        for view in queries:
            result = refiner.refine(view.load_image(), view.camera, view.cam_from_world.clone(), scene, renderer)
            pose = result.cam_from_world.double()
            errors.append((float(rotation_error_deg(pose, view.cam_from_world)), float(center_error(pose, view.cam_from_world))))
        recall = 100.0 * sum(r < 0.1 and c < 0.2 for r, c in errors) / len(errors)
        print(f"{name:28s} {statistics.median(r for r, _ in errors):16.4f} {statistics.median(c for _, c in errors):17.4f} "
              f"{recall:17.1f}%", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
