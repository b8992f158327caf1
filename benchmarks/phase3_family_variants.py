"""Benchmark: Phase-3 refiner variants on every run of a survey-family directory, one row per preset.

Re-refines the Phase-2 poses recorded by ``benchmarks/survey_family.py`` (via
``bench_phase3_from_run.refine_run``) with each ``--variant`` (comma-separated ``refiner.*`` overrides;
empty: each run's own refiner config), on the seeds of one split only, so that a setting is chosen
on the dev seeds without the report seeds being looked at:

    python benchmarks/phase3_family_variants.py runs/family --split dev --variant "" --variant "standardize_window=9"

Prints the machine, the command and, per preset and variant, the queries within (0.1 deg, 0.2 m) and
the median rotation / centre error, then the same over all presets and the median refinement
seconds per query.
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
from pathlib import Path

from lsgsfw.data.synthetic_uav.presets import DEV_SEEDS, REPORT_SEEDS
from lsgsfw.runtime import configure_process

sys.path.insert(0, str(Path(__file__).parent))
from bench_phase3_from_run import refine_run  # noqa: E402
from phase23_cases import print_machine  # noqa: E402

FINE = (0.1, 0.2)  # the survey issue's (deg, m) threshold


def family_runs(root: Path, seeds: tuple[int, ...]) -> list[tuple[str, Path]]:
    """(preset, run directory) of every ``PRESET-sSEED`` run under ``root`` with a seed in ``seeds``."""
    found = []
    for run in sorted(root.iterdir()):
        match = re.fullmatch(r"(.+)-s(\d+)", run.name)
        if match and int(match.group(2)) in seeds and (run / "results.jsonl").exists():
            found.append((match.group(1), run))
    return found


def cell(rows: list[dict]) -> str:
    """'k/n · rot° / ctr m' of some queries' rows."""
    within = sum(r["rot"] <= FINE[0] and r["ctr"] <= FINE[1] for r in rows)
    return (f"{within}/{len(rows)} · {statistics.median(r['rot'] for r in rows):.3f}° / "
            f"{statistics.median(r['ctr'] for r in rows):.3f} m")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("family", type=Path, help="a survey_family.py --out directory")
    parser.add_argument("--split", choices=("dev", "report"), default="dev")
    parser.add_argument("--variant", action="append", default=None, help="refiner overrides, e.g. 'standardize_window=9'")
    parser.add_argument("--presets", default="", help="comma-separated presets (default: all found)")
    parser.add_argument("--refine-photos", type=int, default=None,
                        help="hand the refiner this many database photos nearest to the start pose (default: each run's setting)")
    parser.add_argument("--start", choices=("phase2", "truth"), default="phase2",
                        help="refine from the recorded Phase-2 poses, or from the true poses (where the objective's minimum lies)")
    args = parser.parse_args(argv)
    if not args.family.is_dir():
        parser.exit(2, f"phase3_family_variants.py: {args.family} is not a directory\n")
    variants = args.variant if args.variant is not None else [""]
    wanted = {p for p in args.presets.split(",") if p}
    runs = [(preset, run) for preset, run in family_runs(args.family, DEV_SEEDS if args.split == "dev" else REPORT_SEEDS)
            if not wanted or preset in wanted]
    if not runs:
        parser.exit(2, f"phase3_family_variants.py: no {args.split} runs under {args.family}\n")
    configure_process(1, "keep")
    print_machine()
    by_preset: dict[str, dict[str, list[dict]]] = {}
    for preset, run in runs:
        rows, _, _ = refine_run(run, variants, refine_photos=args.refine_photos, start_from=args.start)
        for label, arm_rows in rows.items():
            by_preset.setdefault(preset, {}).setdefault(label, []).extend(arm_rows)
    labels = [variant or "run config" for variant in variants]
    start = "the recorded Phase-2 poses" if args.start == "phase2" else "the true poses"
    print(f"\n{args.split} seeds, Phase 3 from {start}: within {FINE[0]:g} deg / {FINE[1]:g} m, median rotation / centre")
    print("| preset | " + " | ".join(labels) + " |")
    print("|:--|" + "--:|" * len(labels))
    for preset, arms in by_preset.items():
        print(f"| {preset} | " + " | ".join(cell(arms[label]) for label in labels) + " |")
    every = {label: [r for arms in by_preset.values() for r in arms[label]] for label in labels}
    print("| **all** | " + " | ".join(cell(every[label]) for label in labels) + " |")
    for label in labels:
        print(f"[{label}] median refinement {statistics.median(r['s'] for r in every[label]):.2f} s per query")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
