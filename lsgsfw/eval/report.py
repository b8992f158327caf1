"""``report.md`` of one run, and the comparison report of several runs (a sweep).

The tables follow the paper's layout: the phase-ablation recall table (Tab. ablation), median errors
(Tab. DB augmentation / comparison), the challenging-subset medians (Tab. Laplacian mask).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from ..io.atomic import write_json_atomic, write_text_atomic
from .plots import (
    error_cdfs,
    make_split_image,
    plot_error_cdf,
    plot_pass_rate,
    plot_pass_rate_curves,
    plot_top_view,
    save_png,
)
from .summary import recall_of, threshold_label
from .tables import (
    PHASE_ROW_NAMES,
    escape_cell,
    failed_table,
    fmt,
    fmt_percent,
    markdown_table,
    pass_rate_table,
    phase_median_table,
    phase_recall_table,
    timing_table,
)

REPORT_FILE = "report.md"
PLOTS_DIR = "plots"
SPLIT_DIR = "split"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")

COUNTING_NOTE = (
    "Recall and pass rates are over all scored queries (with ground truth, or failed): "
    "**a failed query counts as a miss** in every phase it did not complete (phases it completed before "
    "failing keep their pose). Median errors of a phase are over the queries with ground truth that completed it. "
    "A pose is correct when both errors are strictly below the thresholds."
)


def _safe_name(name: str) -> str:
    """A file stem for a query name (``seq/img 01.jpg`` -> ``seq_img_01``)."""
    stem = str(Path(name).with_suffix("")) if Path(name).suffix.lower() in IMAGE_SUFFIXES else name
    return re.sub(r"[^A-Za-z0-9._-]+", "_", stem).strip("_") or "query"


def _link(target: Path, start: Path) -> str:
    """Markdown-friendly relative path from ``start`` to ``target`` (forward slashes, spaces escaped)."""
    return Path(os.path.relpath(target, start)).as_posix().replace(" ", "%20")


REPROJECTION_NOTE = (
    "Reproj.: the reprojection-equivalent error, the median distance in pixels by which the pose moves the "
    "map's surface seen from the true pose (the map rendered there, alpha >= 0.5): it compares across "
    "altitudes and lenses, where a tilt and a sideways shift that nearly cancel over flat ground do not show "
    "in the rotation and translation errors alone."
)


def _counts_line(summary: dict) -> str:
    counts = summary["counts"]
    return (
        f"Queries: **{counts['total']}** ({counts['ok']} ok, {counts['failed']} failed; "
        f"{counts['scored']} scored; {counts.get('challenging', 0)} in the challenging subset)."
    )


def _challenging_section(summary: dict, unit: str) -> list[str]:
    sub = summary.get("challenging")
    if not sub:
        return ["## Challenging subset", "", "No query is flagged `challenging` in its metadata.", ""]
    thresholds = summary["thresholds"]
    header = ["Method", "Rot. (°) ↓", f"Trans. ({unit}) ↓"] + [threshold_label(r, c, unit) for r, c in thresholds]
    rows = []
    for phase, s in sub["phases"].items():
        rows.append(
            [PHASE_ROW_NAMES.get(phase, f"Phase {phase}"), fmt(s["median_rotation_error_deg"], 4), fmt(s["median_center_error"], 4)]
            + [fmt_percent(recall_of(s, r, c)) for r, c in thresholds]
        )
    counts = sub["counts"]
    return [
        f"## Challenging subset (N = {counts['total']}, {counts['failed']} failed)",
        "",
        "Queries flagged `challenging` (poorly reconstructed regions), as in the Laplacian-mask ablation: "
        "median errors and recall (%).",
        "",
        markdown_table(header, rows),
    ]


def _self_check_section(summary: dict) -> list[str]:
    """The queries the pipeline itself believes failed, and how well that flag matches the truth."""
    check = summary.get("self_check")
    if not check:
        return []
    names = check["believed_failed"]
    lines = [f"## Queries the pipeline believes failed ({len(names)})", "",
             "Flagged when the final pose's confidence (the map rendered there against the query) is below "
             f"pipeline.min_confidence, or when the query failed: {', '.join(names) if names else 'none'}.", ""]
    flag = check.get("flag")
    if flag and flag["failed"] is not None:
        pct = lambda v: "–" if v is None else f"{100 * v:.0f} %"
        lines += [f"Against the truth (failure: outside {flag['threshold'][0]:g}° / {flag['threshold'][1]:g}): "
                  f"precision {pct(flag['precision'])}, recall {pct(flag['recall'])} "
                  f"({flag['flagged']} flagged, {flag['failed']} failed).", ""]
    return lines


def write_report(
    run_dir: Path,
    records: list[dict],
    summary: dict,
    database_centers: np.ndarray | None = None,
    split_images: Sequence[tuple[str, np.ndarray, np.ndarray]] = (),
    *,
    unit: str = "m",
    split_dir: Path | None = None,
    title: str | None = None,
    database_poses: Sequence[tuple[Sequence[float], Sequence[float]]] = (),
) -> Path:
    """Write ``run_dir/report.md`` and its PNG plots (``run_dir/plots/``); returns the report path.

    ``split_images`` are ``(query name, query [H,W,3], render [H,W,3])`` triples, saved as diagonal
    split PNGs under ``split_dir`` (default ``run_dir/split``); the report embeds every PNG found
    there, so images the pipeline saved itself are linked too. ``unit`` names the translation unit.
    ``database_poses`` ((qvec, tvec) pairs) draw the database as frustums in the top view; without
    them ``database_centers`` ``[N, 3]`` are dots. ``plots/error_cdf.json`` holds the data of the
    error CDF plot (:func:`lsgsfw.eval.plots.error_cdfs`).
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    split_dir = Path(split_dir) if split_dir is not None else run_dir / SPLIT_DIR
    for name, query, render in split_images:
        save_png(split_dir / f"{_safe_name(name)}.png", make_split_image(query, render))

    lines = [f"# Localization report: {escape_cell(title or run_dir.name)}", "", _counts_line(summary), "", COUNTING_NOTE,
             f"Translation errors are in scene units ({unit}).", ""]

    if summary["phases"]:
        lines += ["## Phase ablation: recall (%)", "", phase_recall_table(summary, unit), ""]
        lines += ["## Median errors", "", phase_median_table(summary, unit), ""]
        if any(s.get("median_reprojection_px") is not None for s in summary["phases"].values()):
            lines += [REPROJECTION_NOTE, ""]
    else:
        lines += ["## Phase ablation: recall (%)", "", "No query produced a pose.", ""]
    lines += _challenging_section(summary, unit)

    curve = summary.get("pass_rate_curve")
    plots_dir = run_dir / PLOTS_DIR
    if curve:
        pass_png = plot_pass_rate(curve, plots_dir / "pass_rate.png", (summary.get("challenging") or {}).get("pass_rate_curve"))
        lines += [
            f"## Pass rate vs refinement iteration at ({curve['rotation_deg']:g}°, {curve['center']:g}{unit})",
            "",
            f"{curve['num_with_history']} of {curve['num_queries']} scored queries have a refinement history.",
            "The curve follows the pose after each iteration; the refiner returns its best-loss pose, whose pass rate "
            "is the last point (the dot, column `returned`) and equals the Phase 1+2+3 recall at this threshold.",
            "",
            pass_rate_table(curve),
            f"![pass rate vs iteration]({_link(pass_png, run_dir)})",
            "",
        ]

    if summary.get("timings"):
        lines += ["## Timings (seconds per query)", "", timing_table(summary["timings"]), ""]

    failed = summary.get("failed") or []
    lines += [f"## Failed queries ({len(failed)})", ""]
    lines += [failed_table(failed) if failed else "None.", ""]
    lines += _self_check_section(summary)

    lines += _error_cdf_section(records, plots_dir, run_dir, unit)
    pass_center = (summary.get("pass_threshold") or [None, None])[1]
    top_png = plot_top_view(records, plots_dir / "top_view.png", database_centers, database_poses=database_poses,
                            unit=unit, pass_center=pass_center)
    if top_png is not None:
        lines += [
            "## Top view",
            "",
            "One column per phase. Upper row: cameras as frustums whose tick points to the top of their image — "
            "database (grey), query ground truth (green), estimates (red) joined to their ground truth by error lines. "
            f"Lower row: each estimate's x-y error ({unit}) around its ground truth, zoomed to the errors "
            "(dashed: the pass threshold; the worst query is named).",
            "",
            f"![top view]({_link(top_png, run_dir)})",
            "",
        ]

    split_pngs = sorted(split_dir.glob("*.png")) if split_dir.is_dir() else []
    if split_pngs:
        lines += ["## Query vs render (diagonal split)", "",
                  "The queries with the largest final error (translation, then rotation). "
                  "Lower-left: query; upper-right: render at the estimated pose.", ""]
        for png in split_pngs:
            lines += [f"**{escape_cell(png.stem)}**", "", f"![{escape_cell(png.stem)}]({_link(png, run_dir)})", ""]

    report_path = run_dir / REPORT_FILE
    write_text_atomic(report_path, "\n".join(lines))
    return report_path


def _error_cdf_section(records: list[dict], plots_dir: Path, run_dir: Path, unit: str) -> list[str]:
    """The error CDF plot per phase and its data (``plots/error_cdf.json``); nothing without errors."""
    cdfs = error_cdfs(records)
    png = plot_error_cdf(cdfs, plots_dir / "error_cdf.png", unit)
    if png is None:
        return []
    write_json_atomic(plots_dir / "error_cdf.json", cdfs, indent=1)
    return ["## Error distribution", "",
            f"Cumulative share of the scored queries under a rotation / translation ({unit}) error, per phase; "
            "failed queries never arrive, so a curve ends below 100 % when some failed.", "",
            f"![error CDF]({_link(png, run_dir)})", ""]


# --------------------------------------------------------------------------------------------------
# comparison of several runs


def comparison_tables(rows: Sequence[dict], thresholds: Sequence[Sequence[float]], unit: str = "m") -> str:
    """Markdown of the comparison tables; each row dict has ``method``, ``scene``, ``summary``,
    ``run_dirs`` (list of str) and optionally ``note``.

    Layout: methods as rows and scenes as column groups, as the paper's ablation tables.
    """
    scenes = list(dict.fromkeys(row["scene"] for row in rows))
    methods = list(dict.fromkeys(row["method"] for row in rows))
    by_key = {(row["method"], row["scene"]): row for row in rows}
    multi_scene = len(scenes) > 1

    def scene_prefix(scene: str) -> str:
        return f"{scene} " if multi_scene else ""

    def final_phase(summary: dict) -> dict | None:
        phase = summary.get("final_phase")
        return summary["phases"].get(phase) if phase else None

    out = []
    # Tab. ablation: recall (%) of each run's final phase
    header = ["Method"] + [f"{scene_prefix(s)}{threshold_label(r, c, unit)}" for s in scenes for r, c in thresholds]
    table_rows = []
    for method in methods:
        cells = [escape_cell(method)]
        for scene in scenes:
            row = by_key.get((method, scene))
            phase = final_phase(row["summary"]) if row else None
            cells += [fmt_percent(recall_of(phase, r, c)) if phase else "–" for r, c in thresholds]
        table_rows.append(cells)
    out += ["## Recall (%) of the final phase", "", markdown_table(header, table_rows), ""]

    # Tab. DB augmentation: median rotation / translation
    header = ["Method"] + [f"{scene} Rot. (°) / Trans. ({unit})" if multi_scene else f"Rot. (°) / Trans. ({unit})" for scene in scenes]
    table_rows = []
    for method in methods:
        cells = [escape_cell(method)]
        for scene in scenes:
            row = by_key.get((method, scene))
            phase = final_phase(row["summary"]) if row else None
            cells.append(
                f"{fmt(phase['median_rotation_error_deg'], 4)}° / {fmt(phase['median_center_error'], 4)}{unit}" if phase else "–"
            )
        table_rows.append(cells)
    out += ["## Median errors of the final phase", "", markdown_table(header, table_rows), ""]

    # Tab. Laplacian mask: challenging subset, scenes as row groups
    header = ["Scene (N)", "Method", "Rot. (°) ↓", f"Trans. ({unit}) ↓"]
    table_rows = []
    for scene in scenes:
        first = True
        for method in methods:
            row = by_key.get((method, scene))
            sub = row["summary"].get("challenging") if row else None
            if not sub:
                continue
            phase = final_phase(sub)
            scene_cell = f"{escape_cell(scene)} ({sub['counts']['total']})" if first else ""
            first = False
            table_rows.append(
                [scene_cell, escape_cell(method),
                 fmt(phase["median_rotation_error_deg"], 4) if phase else "–",
                 fmt(phase["median_center_error"], 4) if phase else "–"]
            )
    out += ["## Challenging subset: median errors of the final phase", ""]
    out += [markdown_table(header, table_rows, align="llrr") if table_rows else "No run has queries flagged `challenging`.", ""]

    # runs: counts, timing, folders
    header = ["Method", "Scene", "Final phase", "Queries", "Failed", "Median time (s)", "Run folder(s)"]
    table_rows = []
    for row in rows:
        summary = row["summary"]
        total = (summary.get("timings") or {}).get("total")
        folders = ", ".join(escape_cell(d) for d in row["run_dirs"])
        if row.get("note"):
            folders += f" ({escape_cell(row['note'])})"
        table_rows.append(
            [escape_cell(row["method"]), escape_cell(row["scene"]), summary.get("final_phase") or "–",
             str(summary["counts"]["total"]), str(summary["counts"]["failed"]),
             fmt(total["median_s"], 3) if total else "–", folders]
        )
    out += ["## Runs", "", markdown_table(header, table_rows, align="llrrrrl"), ""]
    return "\n".join(out)


def overview_table(rows: Sequence[dict], thresholds: Sequence[Sequence[float]], unit: str = "m") -> str:
    """One table, one row per run: final-phase recall (%) per threshold, median errors, counts."""
    multi_scene = len({row["scene"] for row in rows}) > 1
    header = ["Method"] + (["Scene"] if multi_scene else []) + [threshold_label(r, c, unit) for r, c in thresholds]
    header += ["Rot. (°) ↓", f"Trans. ({unit}) ↓", "Queries", "Failed"]
    table_rows = []
    for row in rows:
        summary = row["summary"]
        phase = summary["phases"].get(summary["final_phase"]) if summary.get("final_phase") else None
        cells = [escape_cell(row["method"])] + ([escape_cell(row["scene"])] if multi_scene else [])
        cells += [fmt_percent(recall_of(phase, r, c)) if phase else "–" for r, c in thresholds]
        cells += [fmt(phase["median_rotation_error_deg"], 4) if phase else "–", fmt(phase["median_center_error"], 4) if phase else "–"]
        cells += [str(summary["counts"]["total"]), str(summary["counts"]["failed"])]
        table_rows.append(cells)
    return markdown_table(header, table_rows, align="l" * (2 if multi_scene else 1) + "r" * (len(header) - (2 if multi_scene else 1)))


def write_comparison_report(out_dir: Path, rows: Sequence[dict], thresholds: Sequence[Sequence[float]], unit: str = "m",
                            title: str = "Comparison of runs") -> Path:
    """Write ``out_dir/report.md`` with the comparison tables; returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = "\n".join([f"# {escape_cell(title)}", "", COUNTING_NOTE, f"Translation errors are in scene units ({unit}).", "",
                      "## Overview (final phase)", "", overview_table(rows, thresholds, unit), "",
                      comparison_tables(rows, thresholds, unit)])
    curves = [
        (f"{row['method']} ({row['scene']})" if len({r["scene"] for r in rows}) > 1 else row["method"], row["summary"]["pass_rate_curve"])
        for row in rows
        if row["summary"].get("pass_rate_curve")
    ]
    if curves:
        png = plot_pass_rate_curves(curves, out_dir / PLOTS_DIR / "pass_rate.png")
        text += f"\n## Pass rate vs refinement iteration\n\n![pass rate vs iteration]({_link(png, out_dir)})\n"
    path = out_dir / REPORT_FILE
    write_text_atomic(path, text)
    return path


__all__ = ["write_report", "make_split_image", "comparison_tables", "overview_table", "write_comparison_report", "COUNTING_NOTE"]
