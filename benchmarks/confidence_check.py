"""The self-check's confidence of every recorded phase pose of a run, beside its true error.

    python benchmarks/confidence_check.py RUN_DIR [--threshold 0.3]

Re-renders the map at each phase's pose of every query in ``RUN_DIR/results.jsonl`` and prints
``lsgsfw.verification.pose_confidence`` with the rotation / centre error, then the flag's precision
and recall at ``--threshold`` against the truth at (1 deg, 10 m), per phase: the data that places
``pipeline.min_confidence``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lsgsfw.geometry import pose_from_qvec_tvec
from lsgsfw.runtime import configure_process
from lsgsfw.verification import pose_confidence

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import load_run, print_machine  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--threshold", type=float, default=0.3)
    args = parser.parse_args()
    configure_process(1, "keep")
    print_machine()
    cfg, dataset, scene, renderer = load_run(args.run_dir)
    queries = {view.name: view for view in dataset.queries}
    by_phase: dict[str, list[tuple[bool, bool]]] = {}
    for line in (args.run_dir / "results.jsonl").read_text().splitlines():
        record = json.loads(line)
        view = queries[record["name"]]
        image = view.load_image()
        for phase, entry in sorted(record["phases"].items()):
            confidence = pose_confidence(image, view.camera, pose_from_qvec_tvec(entry["qvec"], entry["tvec"]), scene, renderer)
            failed = not (entry["rotation_error_deg"] < 1.0 and entry["center_error"] < 10.0)
            by_phase.setdefault(phase, []).append((confidence < args.threshold, failed))
            print(f"{record['name']} phase {phase}: {entry['rotation_error_deg']:.3f} deg, {entry['center_error']:.2f} m, confidence {confidence:.3f}")
    for phase, pairs in sorted(by_phase.items()):
        flagged = sum(f for f, _ in pairs)
        failed = sum(t for _, t in pairs)
        hits = sum(f and t for f, t in pairs)
        precision = f"{100 * hits / flagged:.0f} %" if flagged else "–"
        recall = f"{100 * hits / failed:.0f} %" if failed else "–"
        print(f"phase {phase}: {flagged} flagged, {failed} failed, precision {precision}, recall {recall}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
