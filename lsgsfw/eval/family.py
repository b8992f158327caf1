"""Tables over a scene family: one row per preset, dev and report seeds side by side.

A family folder holds one run directory per (preset, seed), named ``<preset>-s<seed>``; the
split of seeds into dev and report comes from :mod:`lsgsfw.data.synthetic_uav.presets`. Errors
of all the seeds of a (preset, split) are pooled before recall and medians are taken.
"""

from __future__ import annotations

import math
import re
import statistics
from pathlib import Path
from typing import Any, Iterable

from .metrics import is_failed, phase_errors, phase_reprojection_px
from .records import load_records

RUN_NAME = re.compile(r"^(?P<preset>.+)-s(?P<seed>\d+)$")
#: a query counts as a true failure (for the flag's precision / recall) outside this threshold
FAILURE_THRESHOLD = (1.0, 10.0)


def final_errors(record: dict) -> tuple[float, float] | None:
    """(rotation deg, centre error) of the last phase of ``record``; None when it failed or has no truth."""
    if is_failed(record) or not record.get("phases"):
        return None
    return phase_errors(record, max(record["phases"], key=int))


def is_success(record: dict, threshold: tuple[float, float] = FAILURE_THRESHOLD) -> bool:
    errors = final_errors(record)
    return errors is not None and errors[0] < threshold[0] and errors[1] < threshold[1]


def believed_failed(record: dict) -> bool:
    """The pipeline's own flag (a failed query is always flagged)."""
    return is_failed(record) or bool((record.get("diagnostics") or {}).get("believed_failed", False))


def flag_quality(records: list[dict], threshold: tuple[float, float] = FAILURE_THRESHOLD) -> dict[str, Any]:
    """Precision and recall of the pipeline's failure flag against the truth (failure: outside ``threshold``)."""
    flagged = [believed_failed(r) for r in records]
    failed = [not is_success(r, threshold) for r in records]
    true_positive = sum(f and t for f, t in zip(flagged, failed))
    return {
        "flagged": sum(flagged),
        "failed": sum(failed),
        "precision": true_positive / sum(flagged) if sum(flagged) else None,
        "recall": true_positive / sum(failed) if sum(failed) else None,
    }


def recall(records: list[dict], rotation_deg: float, center: float, phase: str | None = None) -> float:
    """Share of ``records`` within both thresholds (failed queries count as misses)."""
    if not records:
        return math.nan
    hits = 0
    for record in records:
        errors = final_errors(record) if phase is None else phase_errors(record, phase)
        hits += errors is not None and errors[0] < rotation_deg and errors[1] < center
    return hits / len(records)


def medians(records: list[dict], phase: str | None = None) -> tuple[float, float]:
    """Median rotation (deg) and centre error; a failed query counts as an infinite error."""
    pairs = [(final_errors(r) if phase is None else phase_errors(r, phase)) or (math.inf, math.inf) for r in records]
    if not pairs:
        return math.nan, math.nan
    return statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)


def median_reprojection_px(records: list[dict], phase: str | None = None) -> float:
    """Median reprojection-equivalent error (px) of the last phase (or ``phase``); a failed query, or
    one without that phase, counts as infinite; a pose that was not scored (an older run) is left
    out; NaN when none was scored."""
    values = []
    for record in records:
        phases = record.get("phases") or {}
        key = phase if phase is not None else (max(phases, key=int) if phases else None)
        if is_failed(record) or key is None or key not in phases:
            values.append(math.inf)
        elif (pixels := phase_reprojection_px(record, key)) is not None:
            values.append(pixels)
    return statistics.median(values) if any(math.isfinite(v) for v in values) else math.nan


def stage_medians(records: list[dict]) -> dict[str, float]:
    """Median seconds per stage over ``records``."""
    stages: dict[str, list[float]] = {}
    for record in records:
        for stage, seconds in (record.get("timings") or {}).items():
            stages.setdefault(stage, []).append(float(seconds))
    return {stage: statistics.median(values) for stage, values in stages.items()}


def collect_family(root: Path, dev_seeds: Iterable[int], report_seeds: Iterable[int]) -> dict[str, dict[str, list[dict]]]:
    """``{preset: {"dev": records, "report": records}}`` from the run folders under ``root``."""
    dev, report = set(dev_seeds), set(report_seeds)
    family: dict[str, dict[str, list[dict]]] = {}
    for folder in sorted(Path(root).iterdir()):
        match = RUN_NAME.match(folder.name)
        if not match or not (folder / "results.jsonl").is_file():
            continue
        seed = int(match["seed"])
        split = "dev" if seed in dev else "report" if seed in report else None
        if split is None:
            continue
        family.setdefault(match["preset"], {"dev": [], "report": []})[split] += load_records(folder / "results.jsonl")
    return family


THRESHOLDS = ((2.0, 20.0), (1.0, 10.0), (0.1, 0.2))


def _cells(records: list[dict], phase: str | None = None) -> list[str]:
    if not records:
        return ["–"] * (len(THRESHOLDS) + 3)
    rot, centre = medians(records, phase)
    return ([f"{100 * recall(records, *t, phase=phase):.1f}" for t in THRESHOLDS]
            + [f"{rot:.3f}", f"{centre:.3f}", _px(median_reprojection_px(records, phase))])


def family_table(family: dict[str, dict[str, list[dict]]], phase: str | None = None) -> str:
    """Markdown: one row per preset, the dev and report splits side by side (recall % at each
    threshold, median rotation deg / centre error / reprojection-equivalent px), and the flag's
    precision / recall on report."""
    threshold_names = [f"{r:g}°/{c:g}m" for r, c in THRESHOLDS]
    header = ["preset", "n dev", *[f"dev {n}" for n in threshold_names], "dev med °", "dev med m", "dev med px",
              "n rep", *[f"rep {n}" for n in threshold_names], "rep med °", "rep med m", "rep med px", "flag P/R (rep)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join([":--"] + ["--:"] * (len(header) - 1)) + "|"]
    pooled: dict[str, list[dict]] = {"dev": [], "report": []}
    for preset, splits in sorted(family.items()):
        lines.append(_row(preset, splits, phase))
        for split in pooled:
            pooled[split] += splits[split]
    lines.append(_row("**all**", pooled, phase))
    return "\n".join(lines)


def phase_table(family: dict[str, dict[str, list[dict]]], split: str = "report") -> str:
    """Markdown, one row per preset of one split: recall at 1°/10 m after each phase, the final
    phase at every threshold, its medians and the failure flag's precision / recall."""
    lines = ["| preset | queries | P1 1°/10m | P2 1°/10m | P3 2°/20m | P3 1°/10m | P3 0.1°/0.2m | median ° / m / px | flag P / R |",
             "|:--|--:|--:|--:|--:|--:|--:|--:|--:|"]
    pooled: list[dict] = []
    for preset, splits in sorted(family.items()):
        lines.append(_phase_row(preset, splits[split]))
        pooled += splits[split]
    lines.append(_phase_row("**all**", pooled))
    return "\n".join(lines)


def _phase_row(label: str, records: list[dict]) -> str:
    if not records:
        return f"| {label} | 0 |" + " – |" * 7
    rot, centre = medians(records)
    quality = flag_quality(records)
    cells = [f"{100 * recall(records, 1.0, 10.0, phase=p):.1f}" for p in ("1", "2")]
    cells += [f"{100 * recall(records, *t):.1f}" for t in THRESHOLDS]
    cells += [f"{rot:.3f} / {centre:.3f} / {_px(median_reprojection_px(records))}", f"{_pct(quality['precision'])} / {_pct(quality['recall'])} ({quality['flagged']} / {quality['failed']})"]
    return f"| {label} | {len(records)} | " + " | ".join(cells) + " |"


def _row(label: str, splits: dict[str, list[dict]], phase: str | None) -> str:
    quality = flag_quality(splits["report"]) if splits["report"] else None
    flag = "–" if quality is None else f"{_pct(quality['precision'])} / {_pct(quality['recall'])} ({quality['flagged']} flagged, {quality['failed']} failed)"
    cells = [label, str(len(splits["dev"])), *_cells(splits["dev"], phase), str(len(splits["report"])), *_cells(splits["report"], phase), flag]
    return "| " + " | ".join(cells) + " |"


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.0f}%"


def _px(value: float) -> str:
    return "–" if math.isnan(value) else f"{value:.3f}"


__all__ = ["collect_family", "family_table", "phase_table", "flag_quality", "recall", "medians", "median_reprojection_px", "stage_medians", "FAILURE_THRESHOLD"]
