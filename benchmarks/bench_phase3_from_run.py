"""Benchmark: Phase-3 refinement settings re-run from the Phase-2 poses recorded in a run directory.

The search is the same for every setting, so re-refining the recorded Phase-2 poses compares
refiner settings on exactly the inputs the pipeline gave them, at a fraction of the cost of
whole runs. Each ``--variant`` is a comma-separated list of ``refiner.*`` overrides (empty: the
run's own refiner config):

    python benchmarks/bench_phase3_from_run.py RUN_DIR --variant "" --variant "pyramid_levels=3"

Prints the machine, the command, and per variant: recall at the run's thresholds, median
rotation / centre error (all queries and the challenging subset), median iterations, median
refinement seconds per query and milliseconds per iteration; with several variants also each
one's time per iteration against the first one's, per query (the arms of a query run back to back).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import statistics
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lsgsfw.config import EvalConfig
from lsgsfw.data import load_dataset
from lsgsfw.geometry import center_error, rotation_error_deg
from lsgsfw.io.ply import read_ply
from lsgsfw.map_order import MAP_ORDERS, map_in_order
from lsgsfw.plugin import get_plugin_system
from lsgsfw.reference_views import nearest_database_views
from lsgsfw.runtime import configure_process

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import phase2_poses, refiner_overrides  # noqa: E402


def parse_variant(text: str) -> dict:
    """'a=1,b=[3,4]' -> {'a': 1, 'b': [3, 4]} (commas inside [...] belong to the value)."""
    return refiner_overrides([part for part in re.split(r",(?![^\[]*\])", text) if part.strip()])


def refine_run(run_dir: Path, variants: list[str], *, limit: int = 0, renderer_names: list[str] | None = None,
               refiner_defaults: bool = False, map_path: Path | None = None, start_from: str = "phase2",
               refine_photos: int | None = None, per_query: bool = False, map_order: str | None = None):
    """Refine the recorded Phase-2 (or true) poses of ``run_dir`` with each variant (and renderer):
    (rows per arm label, the arms, the renderers); a row holds ``rot``, ``ctr``, ``its``, ``s``,
    ``challenging``, ``name``, ``adapted`` (the refinement used the map adaptation's copy) and
    ``adaptation_ratio`` (its photos' last / first loss; None where it did not run) of one query."""
    cfg = OmegaConf.load(run_dir / "run_config.yaml")
    refine_photos = refine_photos if refine_photos is not None else cfg.pipeline.get("refine_photos", 0)
    dataset = load_dataset(cfg.dataset)
    map_order = map_order or cfg.pipeline.get("map_order", "file")  # runs from before the setting kept the file's order
    scene = map_in_order(dataset.load_scene() if map_path is None else read_ply(map_path), map_order)
    registry = get_plugin_system().registry
    renderers = ({"run config": registry.create("renderer", cfg.renderer)} if renderer_names is None
                 else {name: registry.create("renderer", OmegaConf.create({"name": name})) for name in renderer_names})
    views = {view.name: view for view in dataset.queries}
    starts = {name: pose for name, pose in phase2_poses(run_dir).items() if name in views}
    if limit:
        starts = dict(list(starts.items())[: limit])
    if start_from == "truth":  # a refiner that leaves the true pose shows a biased objective, not a search problem
        starts = {name: views[name].cam_from_world.clone() for name in starts}
    print(f"{len(starts)} queries with a Phase-2 pose from {run_dir}; refined from the {'true' if start_from == 'truth' else 'Phase-2'} poses"
          + (f", {refine_photos} database photos each" if refine_photos else ""))

    arms = []  # (label, refiner, renderer): every variant with every renderer
    for variant in variants:
        base = OmegaConf.create({"name": cfg.refiner.name}) if refiner_defaults else cfg.refiner
        refiner = registry.create("refiner", OmegaConf.merge(base, OmegaConf.create(parse_variant(variant))))
        for renderer_name, renderer in renderers.items():
            label = variant or "run config"
            arms.append((label if len(renderers) == 1 else f"{label}, renderer {renderer_name}", refiner, renderer))
    rows: dict[str, list[dict]] = {label: [] for label, _, _ in arms}
    for name, start in starts.items():  # queries outermost: the arms of one query run back to back
        view = views[name]
        image = view.load_image()
        references = nearest_database_views(dataset.database, start, refine_photos)
        extra = {"references": references} if references else {}
        for label, refiner, renderer in arms:
            t0 = time.perf_counter()
            result = refiner.refine(image, view.camera, start, scene, renderer, **extra)
            seconds = time.perf_counter() - t0
            pose = result.cam_from_world.double()
            adaptation = result.diagnostics.get("map_adaptation") or {}
            rows[label].append({
                "rot": float(rotation_error_deg(pose, view.cam_from_world)), "ctr": float(center_error(pose, view.cam_from_world)),
                "its": int(result.pose_history.shape[0]), "s": seconds, "challenging": bool(view.metadata.get("challenging", False)), "name": name,
                "adapted": bool(adaptation) and not adaptation.get("kept_map", False) and adaptation.get("steps", 0) > 0,
                "adaptation_ratio": (adaptation["last_loss"] / adaptation["first_loss"]
                                     if adaptation.get("first_loss") else None),
            })
            if per_query:
                print(f"  {name} [{label}] {rows[label][-1]['rot']:.4f} deg {rows[label][-1]['ctr']:.4f} | {seconds:.1f} s", flush=True)
    return rows, arms, renderers


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--variant", action="append", default=None, help="refiner overrides, e.g. 'pyramid_levels=3,patience=20'")
    parser.add_argument("--limit", type=int, default=0, help="at most this many queries (0: all)")
    parser.add_argument("--renderer", action="append", default=None,
                        help="render with this registered renderer (its defaults) instead of the run's; repeat it to compare "
                             "renderers query by query in one run (interleaved, so their times share the machine's load)")
    parser.add_argument("--refiner-defaults", action="store_true",
                        help="start each variant from today's refiner defaults, not the run's refiner config (older runs)")
    parser.add_argument("--map", type=Path, default=None,
                        help="refine against this map (a PLY, e.g. the dataset's gt_map.ply) instead of the dataset's map")
    parser.add_argument("--start", choices=("phase2", "truth"), default="phase2",
                        help="refine from the recorded Phase-2 poses, or from the true poses (where the objective's minimum lies)")
    parser.add_argument("--refine-photos", type=int, default=None,
                        help="hand the refiner this many database photos nearest to the start pose (pipeline.refine_photos; "
                             "default: the run's setting)")
    parser.add_argument("--map-order", choices=MAP_ORDERS, default=None,
                        help="the map's Gaussians in this order (pipeline.map_order; default: the run's, file for older runs)")
    parser.add_argument("--per-query", action="store_true", help="print every query's errors per variant")
    args = parser.parse_args(argv)
    variants = args.variant if args.variant is not None else [""]
    cfg = OmegaConf.load(args.run_dir / "run_config.yaml")
    configure_process(cfg.pipeline.get("num_threads", 1), cfg.pipeline.get("allocator", "keep"))
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"machine: {platform.platform()}, {os.cpu_count()} CPUs, torch {torch.__version__} ({torch.get_num_threads()} threads), load {load}")
    print("command: python benchmarks/bench_phase3_from_run.py " + " ".join(f"'{a}'" if (" " in a or not a) else a for a in argv))

    rows, arms, renderers = refine_run(args.run_dir, variants, limit=args.limit, renderer_names=args.renderer,
                                       refiner_defaults=args.refiner_defaults, map_path=args.map, start_from=args.start,
                                       refine_photos=args.refine_photos, per_query=args.per_query,
                                       map_order=args.map_order)
    thresholds = [tuple(t) for t in (cfg.eval.thresholds if "eval" in cfg else EvalConfig().thresholds)]
    for label, arm_rows in rows.items():
        print(f"\nvariant [{label}]")
        for subset, chosen in (("all", arm_rows), ("challenging", [r for r in arm_rows if r["challenging"]])):
            if not chosen:
                continue
            recall = " ".join(f"{sum(r['rot'] <= a and r['ctr'] <= b for r in chosen) / len(chosen) * 100:.1f}%@({a:g},{b:g})" for a, b in thresholds)
            med = lambda key: statistics.median(r[key] for r in chosen)  # noqa: E731
            per_iteration = statistics.median(1e3 * r["s"] / r["its"] for r in chosen)
            print(f"  {subset:11s} n={len(chosen):2d} {recall} | median rot {med('rot'):.4f} deg, centre {med('ctr'):.4f} | "
                  f"{med('its'):.0f} it | {med('s'):.2f} s/query | {per_iteration:.1f} ms/it")
        ratios = sorted(r["adaptation_ratio"] for r in arm_rows if r["adaptation_ratio"] is not None)
        if ratios:  # the map adaptation ran: on how many queries its copy was used, and its loss ratios at the end / the check
            print(f"  map adapted on {sum(r['adapted'] for r in arm_rows)} of {len(arm_rows)} queries; the photos' loss, "
                  f"last / first: {ratios[0]:.3f}-{ratios[-1]:.3f} (median {statistics.median(ratios):.3f})")
    if len(variants) > 1 and len(renderers) == 1:  # per-query time-per-iteration ratios against the first variant
        first = arms[0][0]
        for label, _, _ in arms[1:]:
            ratios = [(b["s"] / b["its"]) / (a["s"] / a["its"]) for a, b in zip(rows[first], rows[label])]
            print(f"median per-query ratio of the time per iteration [{label}] / [{first}]: {statistics.median(ratios):.3f}")
    if len(renderers) > 1:  # per-query time ratios of each renderer against the first, same variant
        first = next(iter(renderers))
        for label, refiner, renderer in arms:
            if label.endswith(f"renderer {first}"):
                continue
            reference = label.rsplit(", renderer ", 1)[0] + f", renderer {first}"
            ratios = [a["s"] / b["s"] for a, b in zip(rows[reference], rows[label])]
            print(f"median per-query time ratio [{reference}] / [{label}]: {statistics.median(ratios):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
