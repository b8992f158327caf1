"""Summary of a run's records: what ``summary.json`` holds and the report's tables are made of.

Conventions (also stated in the report): recall and pass rates are over all scored queries (with
ground truth, or failed); a failed query is a miss in every phase it did not complete. Medians of a
phase are over the queries with ground truth that completed it.
"""

from __future__ import annotations

import math
import statistics
from typing import Iterable, Sequence

from .family import FAILURE_THRESHOLD, believed_failed, flag_quality
from .metrics import is_failed, is_hit, phase_errors, phase_reprojection_px, scored_records

DEFAULT_THRESHOLDS: tuple[tuple[float, float], ...] = ((2.0, 20.0), (1.0, 10.0), (0.1, 0.2))
DEFAULT_PASS_THRESHOLD: tuple[float, float] = (0.1, 0.2)
STAGES = ("retrieval", "relpose", "search", "refine", "total")


def _median(values: Sequence[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def phases_present(records: Iterable[dict]) -> list[str]:
    """Phase keys ("1", "2", "3") that appear in any record, sorted numerically."""
    keys = {key for record in records for key in (record.get("phases") or {})}
    return sorted(keys, key=int)


def threshold_label(rot_thr_deg: float, center_thr: float, unit: str = "m") -> str:
    """``2°/20m`` as in the paper's table headers."""
    return f"{rot_thr_deg:g}°/{center_thr:g}{unit}"


def _phase_summary(records: list[dict], scored: list[dict], phase: str, thresholds) -> dict:
    errors = [e for e in (phase_errors(r, phase) for r in records) if e is not None]
    pixels = [p for p in (phase_reprojection_px(r, phase) for r in records) if p is not None]
    rot = [e[0] for e in errors]
    center = [e[1] for e in errors]
    recalls = []
    for rot_thr, center_thr in thresholds:
        if scored:
            hits = 0
            for record in scored:
                err = phase_errors(record, phase)
                hits += err is not None and is_hit(*err, rot_thr, center_thr)
            value = hits / len(scored)
        else:
            value = None
        recalls.append({"rotation_deg": float(rot_thr), "center": float(center_thr), "recall": value})
    return {
        "num_evaluated": len(errors),
        "median_rotation_error_deg": _median(rot),
        "median_center_error": _median(center),
        "median_reprojection_px": _median(pixels),
        "num_reprojection_scored": len(pixels),
        "mean_rotation_error_deg": float(sum(rot) / len(rot)) if rot else None,
        "mean_center_error": float(sum(center) / len(center)) if center else None,
        "recall": recalls,
    }


#: the phase whose pose the refiner returns (the pass-rate curve's last point)
REFINED_PHASE = "3"


def pass_rate_curve(records: list[dict], pass_threshold: Sequence[float]) -> dict | None:
    """Fraction of scored queries within ``pass_threshold`` after each refinement iteration.

    Entry ``t`` uses element ``t`` of each record's ``refine_history``; a history shorter than the
    longest one (early stop) keeps its last pose. Failed queries and scored queries without history
    are misses. None when no record has a history.

    The history is the pose *after each iteration*, while the refiner returns its best-loss pose:
    ``returned_pass_rate`` is the pass rate of the returned (phase 3) poses, counted as the recall
    of that phase is, so it equals the final recall at ``pass_threshold``; plots and tables draw it
    as the curve's last point.
    """
    rot_thr, center_thr = float(pass_threshold[0]), float(pass_threshold[1])
    scored = scored_records(records)
    histories = []
    for record in scored:
        history = None if is_failed(record) else record.get("refine_history")
        if history:
            rot = list(history.get("rotation_error_deg") or [])
            center = list(history.get("center_error") or [])
            length = min(len(rot), len(center))
            histories.append((rot[:length], center[:length]) if length else None)
        else:
            histories.append(None)
    num_iterations = max((len(h[0]) for h in histories if h), default=0)
    if num_iterations == 0:
        return None
    passes = [0] * num_iterations
    for history in histories:
        if history is None:
            continue
        rot, center = history
        for t in range(num_iterations):
            index = min(t, len(rot) - 1)
            passes[t] += is_hit(_num(rot[index]), _num(center[index]), rot_thr, center_thr)
    return {
        "rotation_deg": rot_thr,
        "center": center_thr,
        "num_queries": len(scored),
        "num_with_history": sum(h is not None for h in histories),
        "iterations": list(range(num_iterations)),
        "pass_rate": [count / len(scored) for count in passes],
        "returned_pass_rate": _returned_pass_rate(scored, rot_thr, center_thr),
    }


def _returned_pass_rate(scored: list[dict], rot_thr: float, center_thr: float) -> float:
    """Fraction of ``scored`` whose returned (phase 3) pose is within both thresholds."""
    hits = 0
    for record in scored:
        errors = phase_errors(record, REFINED_PHASE)
        hits += errors is not None and is_hit(*errors, rot_thr, center_thr)
    return hits / len(scored)


def _num(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def timing_summary(records: list[dict]) -> dict:
    """Per stage: median / mean / total seconds over successful queries that timed it."""
    stages = list(STAGES) + sorted(
        {k for r in records for k in (r.get("timings") or {})} - set(STAGES)
    )
    out = {}
    for stage in stages:
        values = [
            float(r["timings"][stage])
            for r in records
            if not is_failed(r) and isinstance((r.get("timings") or {}).get(stage), (int, float))
        ]
        if values:
            out[stage] = {
                "median_s": _median(values),
                "mean_s": sum(values) / len(values),
                "total_s": sum(values),
                "count": len(values),
            }
    return out


def _subset_summary(records: list[dict], thresholds, pass_threshold) -> dict:
    scored = scored_records(records)
    phases = phases_present(records)
    return {
        "counts": {
            "total": len(records),
            "ok": sum(not is_failed(r) for r in records),
            "failed": sum(is_failed(r) for r in records),
            "scored": len(scored),
        },
        "phases": {phase: _phase_summary(records, scored, phase, thresholds) for phase in phases},
        "final_phase": phases[-1] if phases else None,
        "pass_rate_curve": pass_rate_curve(records, pass_threshold),
    }


def summarize(
    records: list[dict],
    thresholds: Sequence[Sequence[float]] = DEFAULT_THRESHOLDS,
    pass_threshold: Sequence[float] = DEFAULT_PASS_THRESHOLD,
) -> dict:
    """JSON-serialisable summary of a run (see the module docstring for the counting rules).

    Keys: ``counts`` {total, ok, failed, scored, challenging}, ``thresholds``, ``pass_threshold``,
    ``phases`` {"1": {num_evaluated, median_rotation_error_deg, median_center_error, mean_*,
    recall: [{rotation_deg, center, recall}] in threshold order}}, ``final_phase``,
    ``pass_rate_curve`` (or None), ``timings`` {stage: {median_s, mean_s, total_s, count}},
    ``failed`` [{name, failed_stage, error}], ``challenging`` (same keys as the top level minus
    timings/failed/challenging, or None when no query is flagged).
    """
    thresholds = [[float(a), float(b)] for a, b in thresholds]
    pass_threshold = [float(pass_threshold[0]), float(pass_threshold[1])]
    summary = _subset_summary(records, thresholds, pass_threshold)
    challenging = [r for r in records if (r.get("metadata") or {}).get("challenging")]
    summary["counts"]["challenging"] = len(challenging)
    summary["thresholds"] = thresholds
    summary["pass_threshold"] = pass_threshold
    summary["timings"] = timing_summary(records)
    summary["failed"] = [
        {"name": r["name"], "failed_stage": r.get("failed_stage"), "error": r.get("error")}
        for r in records
        if is_failed(r)
    ]
    summary["challenging"] = _subset_summary(challenging, thresholds, pass_threshold) if challenging else None
    summary["self_check"] = self_check(records)
    return summary


def self_check(records: list[dict]) -> dict | None:
    """Names the pipeline flagged as believed failed and, with ground truth, the flag's precision / recall
    (None when no record carries a confidence)."""
    if not any("confidence" in (r.get("diagnostics") or {}) for r in records):
        return None
    scored = scored_records(records)
    flag = {**flag_quality(scored), "threshold": list(FAILURE_THRESHOLD)} if scored else None
    return {"believed_failed": sorted(r["name"] for r in records if believed_failed(r)), "flag": flag}


def recall_of(summary_phase: dict, rot_thr_deg: float, center_thr: float) -> float | None:
    """The recall entry of a phase summary for one threshold pair (None when not computed)."""
    for entry in summary_phase.get("recall", []):
        if math.isclose(entry["rotation_deg"], rot_thr_deg) and math.isclose(entry["center"], center_thr):
            return entry["recall"]
    return None


__all__ = [
    "summarize", "pass_rate_curve", "timing_summary", "phases_present", "threshold_label", "recall_of",
    "DEFAULT_THRESHOLDS", "DEFAULT_PASS_THRESHOLD",
]
