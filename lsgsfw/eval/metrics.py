"""Pose errors and recall over ``results.jsonl`` records.

Errors follow the paper's evaluation: rotation = angle of ``R_est R_gt^T`` in degrees, translation =
distance between camera centres in scene units (metres for the synthetic benchmark).

Record conventions (see the record format in the eval docs): ``record["phases"][str(p)]`` holds the
pose of phase ``p`` and its errors (null without ground truth). A query *counts* for recall when it
has ground truth or when it failed. A failed query is a miss in every phase it did not complete;
the phases it completed before failing (the pipeline keeps them) count with their pose, so a
failure in refinement does not change the Phase 1 row. A query without the requested phase is a miss.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np
import torch

from ..geometry import center_error, pose_from_qvec_tvec, rotation_error_deg


def _as_pose(pose) -> torch.Tensor:
    """``[4, 4]`` float64 tensor from a tensor / array / nested list."""
    tensor = torch.as_tensor(np.asarray(pose, dtype=np.float64) if not torch.is_tensor(pose) else pose).double()
    if tensor.shape[-2:] == (3, 4):  # accept [R|t]
        tensor = torch.cat([tensor, torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=torch.float64)], dim=-2)
    if tensor.shape != (4, 4):
        raise ValueError(f"expected a [4, 4] cam_from_world pose, got shape {tuple(tensor.shape)}")
    return tensor


def pose_errors(est_cam_from_world, gt_cam_from_world) -> tuple[float, float]:
    """``(rotation error in degrees, camera-centre distance)`` between two cam_from_world poses [4, 4]."""
    est = _as_pose(est_cam_from_world)
    gt = _as_pose(gt_cam_from_world)
    return float(rotation_error_deg(est, gt)), float(center_error(est, gt))


def _finite(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def phase_errors(record: dict, phase: int | str) -> tuple[float, float] | None:
    """``(rot_deg, center_err)`` of one phase of a record, None when unknown.

    Stored errors are used; when they are null but both the estimate and ``gt`` poses are there, the
    errors are computed from the poses (a record written by a tool that did not fill them in).
    """
    entry = (record.get("phases") or {}).get(str(phase))
    if not entry:
        return None
    rot = _finite(entry.get("rotation_error_deg"))
    center = _finite(entry.get("center_error"))
    if rot is not None and center is not None:
        return rot, center
    gt = record.get("gt")
    if gt and entry.get("qvec") is not None and entry.get("tvec") is not None:
        est_pose = pose_from_qvec_tvec(entry["qvec"], entry["tvec"])
        gt_pose = pose_from_qvec_tvec(gt["qvec"], gt["tvec"])
        return pose_errors(est_pose, gt_pose)
    return None


def phase_reprojection_px(record: dict, phase: int | str) -> float | None:
    """The reprojection-equivalent error (px) of one phase of a record; None when not scored
    (an older record, no ground truth, or the pose put the whole surface behind the camera)."""
    entry = (record.get("phases") or {}).get(str(phase))
    return _finite(entry.get("reprojection_px")) if entry else None


def has_ground_truth(record: dict) -> bool:
    """Whether the record can be scored: it has a ``gt`` pose or at least one phase error."""
    if record.get("gt"):
        return True
    return any(
        _finite((entry or {}).get("rotation_error_deg")) is not None
        for entry in (record.get("phases") or {}).values()
    )


def is_failed(record: dict) -> bool:
    return record.get("status", "ok") != "ok"


def scored_records(records: Iterable[dict]) -> list[dict]:
    """The records that count for recall: with ground truth, or failed (a failure is never dropped).

    When no record of the list has ground truth (queries without poses) the result is empty.
    """
    records = list(records)
    if not any(has_ground_truth(r) for r in records):
        return []
    return [r for r in records if has_ground_truth(r) or is_failed(r)]


def is_hit(rot_deg: float | None, center_err: float | None, rot_thr_deg: float, center_thr: float) -> bool:
    """A pose is correct when both errors are strictly below their thresholds."""
    return rot_deg is not None and center_err is not None and rot_deg < rot_thr_deg and center_err < center_thr


def recall(records: list[dict], phase: int | str, rot_thr_deg: float, center_thr: float) -> float:
    """Fraction in [0, 1] of scored queries whose ``phase`` pose is within both thresholds.

    Queries without that phase (failed before completing it, or a run with fewer phases) count as
    misses; NaN when no query has ground truth.
    """
    scored = scored_records(records)
    if not scored:
        return float("nan")
    hits = 0
    for record in scored:
        errors = phase_errors(record, phase)
        if errors is not None and is_hit(*errors, rot_thr_deg, center_thr):
            hits += 1
    return hits / len(scored)


__all__ = ["pose_errors", "phase_errors", "phase_reprojection_px", "recall", "has_ground_truth", "is_failed", "scored_records", "is_hit"]
