"""Localize the survey scene family (dev and/or report seeds) and print one row per preset.

    python benchmarks/survey_family.py --out runs/family/default --split dev [--jobs 2] [--query-shards 2] -- searcher=pnp ...

Runs ``lsgsfw localize`` once per (preset, seed) into ``OUT/<preset>-s<seed>`` (an existing run
resumes), then prints the machine, the command, the per-phase tables (recall %, medians) with
the dev and report seeds side by side, the failure flag's precision / recall and the median
seconds per stage. Choose settings on ``--split dev`` only; ``--split report`` is for publishing.
The photo world of the same layouts (photos ray-cast, maps fitted by ``lsgsfw fit`` on first use):

    python benchmarks/survey_family.py --out runs/photo_family --split dev --seeds 0 -- dataset.world=photo
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from lsgsfw.data.synthetic_uav.presets import DEV_SEEDS, REPORT_SEEDS, SURVEY_PRESETS
from lsgsfw.eval.family import collect_family, family_table, phase_table, stage_medians

sys.path.insert(0, str(Path(__file__).parent))
from phase23_cases import print_machine  # noqa: E402


def run_one(out: Path, preset: str, seed: int, shards: int, overrides: list[str]) -> tuple[str, float, int]:
    run_dir = out / f"{preset}-s{seed}"
    command = ["lsgsfw", "localize", f"dataset.preset={preset}", f"dataset.seed={seed}", f"hydra.run.dir={run_dir}", "progress=false"]
    if shards > 1:
        command += [f"query.num_shards={shards}", "query.shard=0"]
    command += overrides
    start = time.perf_counter()
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / "benchmark.log", "w") as log:
        code = subprocess.call(command, stdout=log, stderr=subprocess.STDOUT)
    return f"{preset}-s{seed}", time.perf_counter() - start, code


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--split", choices=("dev", "report", "both"), default="dev")
    parser.add_argument("--presets", default=",".join(SURVEY_PRESETS), help="comma-separated survey presets")
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel (each uses one torch thread)")
    parser.add_argument("--seeds", default="", help="comma-separated seeds: only these of the split's (a quicker first look)")
    parser.add_argument("--query-shards", type=int, default=1, help="localize every n-th query only (quick dev loops)")
    parser.add_argument("--no-run", action="store_true", help="only print the tables of existing runs")
    parser.add_argument("overrides", nargs="*", help="lsgsfw localize overrides (after --)")
    args = parser.parse_args()
    presets = [p for p in args.presets.split(",") if p]
    unknown = sorted(set(presets) - set(SURVEY_PRESETS))
    if unknown:
        parser.error(f"unknown survey presets {unknown}; available: {sorted(SURVEY_PRESETS)}")
    seeds = {"dev": DEV_SEEDS, "report": REPORT_SEEDS, "both": DEV_SEEDS + REPORT_SEEDS}[args.split]
    if args.seeds:
        chosen = [int(seed) for seed in args.seeds.split(",") if seed.strip()]
        if not set(chosen) <= set(seeds):
            parser.error(f"--seeds {args.seeds}: not all among the {args.split} seeds {list(seeds)}")
        seeds = tuple(chosen)
    jobs = [(preset, seed) for seed in seeds for preset in presets]

    print_machine()
    if not args.no_run:
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for name, seconds, code in pool.map(lambda job: run_one(args.out, *job, args.query_shards, args.overrides), jobs):
                print(f"  {name}: {seconds:.0f} s" + (f"  (exit code {code}, see {args.out / name / 'benchmark.log'})" if code else ""), flush=True)

    family = collect_family(args.out, DEV_SEEDS, REPORT_SEEDS)
    family = {preset: splits for preset, splits in family.items() if preset in presets}
    records = [r for splits in family.values() for split in splits.values() for r in split]
    if not records:
        print("no results")
        return 1
    phases = sorted({p for r in records for p in (r.get("phases") or {})}, key=int)
    for phase in phases:
        print(f"\nPhase {phase} (recall % at rotation/centre thresholds, medians; a failed query counts as infinite error)\n")
        print(family_table(family, phase=phase))
    print("\nFinal phase, with the failure flag (precision / recall against the truth at 1°/10 m, report seeds)\n")
    print(family_table(family))
    for split in ("dev", "report"):
        if any(splits[split] for splits in family.values()):
            print(f"\n{split} seeds, per phase (flag: precision / recall, flagged / failed at 1°/10 m)\n")
            print(phase_table(family, split))
    print("\nmedian seconds per query and stage (all runs):",
          ", ".join(f"{k} {v:.2f}" for k, v in sorted(stage_medians(records).items())))
    totals = [float(r["timings"]["total"]) for r in records if "total" in (r.get("timings") or {})]
    if totals:
        print(f"median total {statistics.median(totals):.1f} s over {len(totals)} queries")
    return 0


if __name__ == "__main__":
    sys.exit(main())
