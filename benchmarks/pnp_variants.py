"""Phase-2 PnP settings compared on the candidates a run recorded.

For every query of RUN_DIR (a run with Phase 2), the top-3 real retrieval candidates it recorded
are rendered and searched with each ``--variant`` of ``searcher=pnp`` settings (all candidates,
lowest loss wins). Prints per query the inliers and errors, then per variant how many queries got
a pose, how many landed within (1 deg, 10 m) and (0.1 deg, 0.2 m), and the median errors of the posed.

    python benchmarks/pnp_variants.py RUN_DIR --variant "" --variant "max_keypoints=8000,contrast_threshold=0.01"
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import center_error, rotation_error_deg
from lsgsfw.plugin import get_plugin_system
from lsgsfw.runtime import configure_process
from lsgsfw.types import SearchProblem

sys.path.insert(0, str(Path(__file__).parent))
from bench_phase3_from_run import parse_variant  # noqa: E402
from phase23_cases import load_run, print_machine  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--variant", action="append", default=None, help="searcher overrides, e.g. 'ratio=0.9,mutual=false'")
    args = parser.parse_args()
    configure_process(1, "keep")
    print_machine()
    cfg, dataset, scene, renderer = load_run(args.run_dir)
    registry = get_plugin_system().registry
    schema = registry.get("searcher", "pnp").schema
    variants = {text or "[defaults]": parse_variant(text) for text in (args.variant or [""])}
    queries = {view.name: view for view in dataset.queries}
    database = {view.name: view for view in dataset.database}
    errors: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
    for line in (args.run_dir / "results.jsonl").read_text().splitlines():
        record = json.loads(line)
        query = queries[record["name"]]
        image = query.load_image()
        names = [c["name"] for c in record["diagnostics"].get("candidates", []) if c["source"] == "real"][:3]
        for label, overrides in variants.items():
            searcher = registry.create("searcher", OmegaConf.merge(OmegaConf.structured(schema), overrides))
            best = None
            for name in names:
                reference = database[name].cam_from_world.double()
                with torch.no_grad():
                    render = renderer.render(scene, query.camera, reference.to(scene.dtype))
                photo = database[name].load_image() if getattr(searcher, "uses_reference_photo", False) else None
                problem = SearchProblem(image, query.camera, reference[:3, :3], torch.zeros(2), torch.zeros(3), 1.0, reference, render, query.camera, photo)
                try:
                    result = searcher.search(problem, scene, renderer)
                except ValueError:
                    continue
                if best is None or result.loss < best.loss:
                    best = result
            if best is None:
                print(f"{record['name']} {label}: no pose")
                continue
            rotation = float(rotation_error_deg(best.cam_from_world, query.cam_from_world))
            centre = float(center_error(best.cam_from_world, query.cam_from_world))
            errors[label].append((rotation, centre))
            print(f"{record['name']} {label}: {best.diagnostics['num_inliers']} inliers, {rotation:.3f} deg, {centre:.2f} m", flush=True)
    for label, found in errors.items():
        coarse = sum(r < 1.0 and c < 10.0 for r, c in found)
        fine = sum(r < 0.1 and c < 0.2 for r, c in found)
        medians = (f", median {statistics.median(r for r, _ in found):.3f} deg / {statistics.median(c for _, c in found):.3f} m"
                   if found else "")
        print(f"{label}: a pose for {len(found)}, within (1 deg, 10 m) {coarse}, within (0.1 deg, 0.2 m) {fine}{medians}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
