"""``lsgsfw report RUN_DIR [RUN_DIR ...] [--out DIR]``: summaries and reports of runs.

* One run folder: (re)write its ``summary.json`` and ``report.md`` (with plots), in the folder or in
  ``--out``.
* ``--family DIR``: the survey scene family (``DIR/<preset>-s<seed>/`` run folders, as
  ``benchmarks/survey_family.py`` writes them): one row per preset with the dev and report seeds
  side by side, per phase, and the failure flag's precision / recall; also written to ``DIR/family.md``.
* Several run folders, or a sweep folder (Hydra multirun: ``<n>_<overrides>/`` jobs): one comparison
  table, one row per run, labelled by the overrides that differ; shards of one run are merged. It is
  written as ``report.md`` + ``comparison.json`` to ``--out``, or to the sweep folder when a single
  folder was given; the tables are also printed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from ..errors import OneLineArgumentParser, UserError
from ..eval.compare import RunGroup, collect_runs
from ..eval.records import to_json_line
from ..eval.report import overview_table, write_comparison_report, write_report
from ..eval.summary import DEFAULT_PASS_THRESHOLD, DEFAULT_THRESHOLDS, summarize
from ..eval.tables import phase_median_table, phase_recall_table
from ..io.atomic import write_text_atomic

SUMMARY_FILE = "summary.json"
COMPARISON_FILE = "comparison.json"
DATABASE_CENTERS_FILE = "database_centers.npy"


class RunFolderError(UserError, ValueError):
    """A run folder holds a file the report cannot use; the message names it."""


def _eval_settings(config: dict | None, run_dir: Path | None = None) -> tuple[list, list]:
    """Recall thresholds and pass threshold of a run, else the defaults.

    Looked up in the run config's ``eval`` node, then Hydra's ``.hydra/config.yaml`` (the pipeline's
    ``run_config.yaml`` leaves ``eval`` out: it does not change results), then an existing summary.json.
    """
    eval_cfg = (config or {}).get("eval") or {}
    if not eval_cfg and run_dir is not None:
        hydra_config = run_dir / ".hydra" / "config.yaml"
        if hydra_config.is_file():
            from omegaconf import OmegaConf

            eval_cfg = (OmegaConf.to_container(OmegaConf.load(hydra_config), resolve=False) or {}).get("eval") or {}
        elif (run_dir / SUMMARY_FILE).is_file():
            previous = json.loads((run_dir / SUMMARY_FILE).read_text(encoding="utf-8"))
            eval_cfg = {k: previous[k] for k in ("thresholds", "pass_threshold") if previous.get(k)}
    thresholds = eval_cfg.get("thresholds", DEFAULT_THRESHOLDS)
    pass_threshold = eval_cfg.get("pass_threshold", DEFAULT_PASS_THRESHOLD)
    try:
        thresholds = [[float(a), float(b)] for a, b in thresholds]
        pass_threshold = [float(pass_threshold[0]), float(pass_threshold[1])]
    except (TypeError, ValueError) as error:
        where = run_dir if run_dir is not None else "the run config"
        raise RunFolderError(f"{where}: eval.thresholds / eval.pass_threshold are not number pairs: {error}") from error
    return thresholds, pass_threshold


def _unit(config: dict | None, run_dir: Path | None = None) -> str:
    """Translation unit for the tables: the run config's ``dataset.unit``, else the unit the run's
    summary.json recorded (the pipeline resolves it from the dataset), else metres."""
    dataset = (config or {}).get("dataset") or {}
    unit = dataset.get("unit")
    if not (isinstance(unit, str) and unit) and run_dir is not None and (run_dir / SUMMARY_FILE).is_file():
        try:
            unit = json.loads((run_dir / SUMMARY_FILE).read_text(encoding="utf-8")).get("unit")
        except (ValueError, AttributeError):
            unit = None
    return unit if isinstance(unit, str) and unit else "m"


def write_plain_json(path: Path, payload) -> None:
    """``payload`` as indented JSON, NaN written as null (as in ``results.jsonl``), atomically."""
    write_text_atomic(path, json.dumps(json.loads(to_json_line(payload)), indent=2) + "\n")


def load_database_centers(run_dir: Path) -> np.ndarray | None:
    path = run_dir / DATABASE_CENTERS_FILE
    if not path.is_file():
        return None
    centers = np.load(path)
    if centers.ndim != 2 or centers.shape[1] != 3:
        raise RunFolderError(f"{path}: expected database camera centres [N, 3], got shape {centers.shape}")
    return centers


def report_group(group: RunGroup, out_dir: Path | None = None) -> tuple[dict, Path]:
    """Summarize one run (or merged shards) and write summary.json + report.md; returns (summary, report)."""
    run_dir = group.folders[0].path
    target = Path(out_dir) if out_dir is not None else run_dir
    target.mkdir(parents=True, exist_ok=True)
    thresholds, pass_threshold = _eval_settings(group.config, run_dir)
    unit = _unit(group.config, run_dir)
    summary = summarize(group.records, thresholds, pass_threshold)
    summary["unit"] = unit
    write_plain_json(target / SUMMARY_FILE, summary)
    report = write_report(
        target,
        group.records,
        summary,
        database_centers=load_database_centers(run_dir),
        unit=unit,
        split_dir=run_dir / "split",
        title=run_dir.name if len(group.folders) == 1 else f"{run_dir.name} (+{len(group.folders) - 1} shards)",
    )
    return summary, report


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineArgumentParser(
        prog="lsgsfw report",
        description="Write summary.json + report.md of a run, or one comparison table of several runs / a sweep folder.",
    )
    parser.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR", help="run folder(s) or sweep folder(s)")
    parser.add_argument("--out", type=Path, default=None, help="write the report(s) here instead")
    parser.add_argument("--family", action="store_true", help="RUN_DIR is a scene-family folder: one row per preset, dev and report side by side")
    return parser


def family_report(root: Path) -> str:
    """Markdown tables of a scene-family folder (see the module doc)."""
    from ..data.synthetic_uav.presets import DEV_SEEDS, REPORT_SEEDS
    from ..eval.family import collect_family, family_table

    if not Path(root).is_dir():
        raise RunFolderError(f"{root}: no such folder")
    family = collect_family(root, DEV_SEEDS, REPORT_SEEDS)
    if not family:
        raise RunFolderError(f"{root}: no <preset>-s<seed>/results.jsonl run folders of the dev seeds {list(DEV_SEEDS)} or report seeds {list(REPORT_SEEDS)}")
    phases = sorted({p for splits in family.values() for split in splits.values() for r in split for p in (r.get("phases") or {})}, key=int)
    parts = [f"# Scene family {root.name}: dev seeds {list(DEV_SEEDS)}, report seeds {list(REPORT_SEEDS)}", ""]
    for phase in phases:
        parts += [f"## Phase {phase}", "", family_table(family, phase=phase), ""]
    parts += ["## Final phase and the failure flag (truth: 1°/10 m)", "", family_table(family), ""]
    return "\n".join(parts)


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.family:
        if len(args.run_dirs) != 1:
            print("lsgsfw report: --family takes one family folder", file=sys.stderr)
            return 2
        text = family_report(args.run_dirs[0])
        print(text)
        (args.out or args.run_dirs[0]).mkdir(parents=True, exist_ok=True)
        (Path(args.out or args.run_dirs[0]) / "family.md").write_text(text + "\n", encoding="utf-8")
        return 0
    try:
        groups = collect_runs(args.run_dirs)
    except (FileNotFoundError, ValueError) as error:
        print(f"lsgsfw report: {error}", file=sys.stderr)
        return 2

    if len(groups) == 1:
        group = groups[0]
        out_dir = args.out
        if out_dir is None and len(group.folders) > 1:  # merged shards: report next to them, not in one shard
            out_dir = Path(os.path.commonpath([str(f.path) for f in group.folders]))
        summary, report = report_group(group, out_dir)
        unit = _unit(group.config, group.folders[0].path)
        if summary["phases"]:
            print(phase_recall_table(summary, unit))
            print(phase_median_table(summary, unit))
        print(f"wrote {report} and {report.with_name(SUMMARY_FILE)}")
        return 0

    out_dir = args.out
    if out_dir is None and len(args.run_dirs) == 1:
        out_dir = args.run_dirs[0]
    base = Path(out_dir) if out_dir is not None else Path.cwd()
    rows = []
    for group in groups:
        thresholds, pass_threshold = _eval_settings(group.config, group.folders[0].path)
        missing = [f.path.name for f in group.folders if not f.has_results]
        rows.append(
            {
                "method": group.method,
                "scene": group.scene,
                "run_dirs": [os.path.relpath(f.path, base) for f in group.folders],
                "summary": summarize(group.records, thresholds, pass_threshold),
                "note": f"no results.jsonl in {', '.join(missing)}: the job failed before its first query" if missing else None,
            }
        )
    thresholds, _ = _eval_settings(groups[0].config, groups[0].folders[0].path)
    unit = _unit(groups[0].config, groups[0].folders[0].path)
    print(overview_table(rows, thresholds, unit))
    if out_dir is not None:
        report = write_comparison_report(out_dir, rows, thresholds, unit, title=f"Comparison of {len(rows)} runs")
        write_plain_json(Path(out_dir) / COMPARISON_FILE, {"thresholds": thresholds, "rows": rows})
        print(f"wrote {report} and {Path(out_dir) / COMPARISON_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
