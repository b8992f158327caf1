"""Markdown tables in the layout of the paper's tables (phase ablation, median errors, mask ablation)."""

from __future__ import annotations

from typing import Sequence

from .summary import recall_of, threshold_label

PHASE_ROW_NAMES = {"1": "Phase 1", "2": "Phase 1+2", "3": "Phase 1+2+3"}
MISSING = "–"


def fmt(value, digits: int) -> str:
    """A number with ``digits`` decimals, or an en dash when unknown."""
    return MISSING if value is None else f"{value:.{digits}f}"


def fmt_percent(fraction) -> str:
    """Recall as the paper prints it: percent with two decimals."""
    return MISSING if fraction is None else f"{100.0 * fraction:.2f}"


def escape_cell(text) -> str:
    """Text safe inside a markdown table cell (no pipes, no newlines, bounded length)."""
    text = " ".join(str(text).split())
    text = text.replace("|", "\\|")
    return text if len(text) <= 240 else text[:237] + "..."


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]], align: str | None = None) -> str:
    """A GitHub markdown table; ``align`` is one of l/r/c per column (first left, others right)."""
    align = align or ("l" + "r" * (len(header) - 1))
    marks = {"l": ":--", "r": "--:", "c": ":-:"}
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(marks[a] for a in align) + "|",
    ]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def phase_recall_table(summary: dict, unit: str = "m") -> str:
    """Tab. ablation: one row per phase (Phase 1, 1+2, 1+2+3), recall (%) per threshold pair."""
    thresholds = summary["thresholds"]
    header = ["Method"] + [threshold_label(r, c, unit) for r, c in thresholds]
    rows = []
    for phase, phase_summary in summary["phases"].items():
        rows.append(
            [PHASE_ROW_NAMES.get(phase, f"Phase {phase}")]
            + [fmt_percent(recall_of(phase_summary, r, c)) for r, c in thresholds]
        )
    return markdown_table(header, rows)


def phase_median_table(summary: dict, unit: str = "m") -> str:
    """Median rotation (°) and translation per phase, as the paper's median-error tables, and the
    median reprojection-equivalent error (px) when the run scored it."""
    pixels = any(s.get("median_reprojection_px") is not None for s in summary["phases"].values())
    header = ["Method", "Rot. (°) ↓", f"Trans. ({unit}) ↓"] + (["Reproj. (px) ↓"] if pixels else []) + ["N"]
    rows = [
        [PHASE_ROW_NAMES.get(phase, f"Phase {phase}"), fmt(s["median_rotation_error_deg"], 4), fmt(s["median_center_error"], 4)]
        + ([fmt(s.get("median_reprojection_px"), 3)] if pixels else [])
        + [str(s["num_evaluated"])]
        for phase, s in summary["phases"].items()
    ]
    return markdown_table(header, rows)


def pass_rate_table(curve: dict, num_columns: int = 6) -> str:
    """Pass rate (%) at a few evenly spaced iterations (always the first and the last), then of the
    returned pose when the curve has it."""
    iterations = curve["iterations"]
    count = len(iterations)
    if count <= num_columns:
        picks = list(range(count))
    else:
        picks = sorted({round(i * (count - 1) / (num_columns - 1)) for i in range(num_columns)})
    header = ["Iteration"] + [str(iterations[i]) for i in picks]
    rows = [["Pass rate (%)"] + [fmt_percent(curve["pass_rate"][i]) for i in picks]]
    if curve.get("returned_pass_rate") is not None:  # the best-loss pose the refiner returns
        header.append("returned")
        rows[0].append(fmt_percent(curve["returned_pass_rate"]))
    return markdown_table(header, rows)


def timing_table(timings: dict) -> str:
    header = ["Stage", "Median (s)", "Mean (s)", "Total (s)", "N"]
    rows = [
        [stage, fmt(t["median_s"], 3), fmt(t["mean_s"], 3), fmt(t["total_s"], 2), str(t["count"])]
        for stage, t in timings.items()
    ]
    return markdown_table(header, rows)


def failed_table(failed: list[dict]) -> str:
    header = ["Query", "Stage", "Error"]
    rows = [[escape_cell(f["name"]), escape_cell(f.get("failed_stage") or "?"), escape_cell(f.get("error") or "")] for f in failed]
    return markdown_table(header, rows, align="lll")


__all__ = [
    "fmt", "fmt_percent", "escape_cell", "markdown_table", "phase_recall_table", "phase_median_table",
    "pass_rate_table", "timing_table", "failed_table", "PHASE_ROW_NAMES",
]
