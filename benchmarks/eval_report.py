"""Benchmark of the evaluation path on synthetic records: append (fsync each), read, summarize, report.

    python benchmarks/eval_report.py [--records 2000] [--iterations 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from lsgsfw.eval.records import append_record, read_records
from lsgsfw.eval.report import write_report
from lsgsfw.eval.summary import summarize


def synthetic_record(index: int, iterations: int, rng: np.random.Generator) -> dict:
    """A record with random errors shrinking by phase and a refinement history."""
    return {
        "name": f"q{index:06d}",
        "status": "ok" if index % 50 else "failed",
        "error": None if index % 50 else "RuntimeError: synthetic failure",
        "failed_stage": None if index % 50 else "search",
        "phases": {
            str(p): {"qvec": [1.0, 0.0, 0.0, 0.0], "tvec": rng.normal(size=3).tolist(),
                     "rotation_error_deg": float(rng.exponential(1.0 / p)), "center_error": float(rng.exponential(10.0 / p**2))}
            for p in (1, 2, 3)
        },
        "gt": {"qvec": [1.0, 0.0, 0.0, 0.0], "tvec": [0.0, 0.0, 0.0]},
        "timings": {"retrieval": 0.1, "search": 0.5, "refine": 2.0, "total": 2.6},
        "refine_history": {"rotation_error_deg": rng.exponential(0.1, iterations).tolist(),
                           "center_error": rng.exponential(0.2, iterations).tolist()},
        "metadata": {"challenging": index % 5 == 0},
        "diagnostics": {},
    }


def median_seconds(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=2000)
    parser.add_argument("--iterations", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"machine: {platform.platform()}, {os.cpu_count()} CPUs, torch {torch.__version__}")
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    rng = np.random.default_rng(0)
    records = [synthetic_record(i, args.iterations, rng) for i in range(args.records)]
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp)

        def append_all():
            path = run_dir / "results.jsonl"
            path.unlink(missing_ok=True)
            for record in records:
                append_record(path, record)

        results = {
            "append (per record, fsync)": median_seconds(append_all, args.repeats) / args.records,
            "read_records": median_seconds(lambda: read_records(run_dir / "results.jsonl"), args.repeats),
            "summarize": median_seconds(lambda: summarize(records), args.repeats),
            "write_report (with plots)": median_seconds(lambda: write_report(run_dir, records, summarize(records)), args.repeats),
        }
    print(f"{args.records} records, {args.iterations} refinement iterations each; medians of {args.repeats} runs:")
    for name, seconds in results.items():
        print(f"  {name:28s} {seconds * 1e3:9.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
