"""Pose errors and recall against hand-computed cases."""

import math

import numpy as np
import pytest
import torch

from lsgsfw.eval.metrics import phase_errors, pose_errors, recall
from lsgsfw.eval.records import make_record
from lsgsfw.geometry import pose_from_rotation_center, so3_exp


def pose(axis_angle_deg=(0.0, 0.0, 0.0), center=(0.0, 0.0, 0.0)):
    phi = torch.deg2rad(torch.tensor(axis_angle_deg, dtype=torch.float64))
    return pose_from_rotation_center(so3_exp(phi), torch.tensor(center, dtype=torch.float64))


def test_identical_poses_have_zero_error():
    p = pose((10.0, -20.0, 30.0), (1.0, 2.0, 3.0))
    rot, center = pose_errors(p, p)
    assert rot == pytest.approx(0.0, abs=1e-6)
    assert center == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("axis", [(180.0, 0.0, 0.0), (0.0, 180.0, 0.0), (0.0, 0.0, 180.0)])
def test_180_degree_rotation(axis):
    rot, center = pose_errors(pose(axis), pose())
    assert rot == pytest.approx(180.0, abs=1e-6)
    assert center == pytest.approx(0.0, abs=1e-9)  # both centres at the origin


def test_180_degrees_about_a_diagonal_axis_from_a_rotated_reference():
    axis = np.array([1.0, 1.0, 1.0]) / math.sqrt(3.0)
    gt = pose((30.0, 40.0, -50.0))
    flip = so3_exp(torch.tensor(axis * math.pi))
    est = gt.clone()
    est[:3, :3] = flip @ gt[:3, :3]  # R_est R_gt^T = flip
    rot, _ = pose_errors(est, gt)
    assert rot == pytest.approx(180.0, abs=1e-6)


def test_hand_computed_rotation_and_centre():
    # 3 deg about z, centre moved by (3, 4, 0): distance 5
    rot, center = pose_errors(pose((0.0, 0.0, 3.0), (3.0, 4.0, 10.0)), pose((0.0, 0.0, 0.0), (0.0, 0.0, 10.0)))
    assert rot == pytest.approx(3.0, abs=1e-9)
    assert center == pytest.approx(5.0, abs=1e-9)


def test_centre_error_is_not_the_translation_difference():
    # same centre, different rotation: t differs, the centre does not
    gt = pose((0.0, 0.0, 0.0), (5.0, 0.0, 0.0))
    est = pose((0.0, 90.0, 0.0), (5.0, 0.0, 0.0))
    assert not torch.allclose(gt[:3, 3], est[:3, 3])
    rot, center = pose_errors(est, gt)
    assert rot == pytest.approx(90.0, abs=1e-9)
    assert center == pytest.approx(0.0, abs=1e-9)


def test_pose_errors_accepts_numpy_and_rejects_bad_shapes():
    p = pose((1.0, 0.0, 0.0)).numpy()
    assert pose_errors(p, np.eye(4))[0] == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(ValueError, match="4, 4"):
        pose_errors(np.eye(3), np.eye(4))


def test_errors_are_computed_from_poses_when_missing_in_the_record():
    gt = pose((0.0, 0.0, 0.0), (0.0, 0.0, 10.0))
    record = make_record("q", {1: pose((0.0, 0.0, 2.0), (0.0, 1.0, 10.0))}, gt)
    record["phases"]["1"]["rotation_error_deg"] = None
    record["phases"]["1"]["center_error"] = None
    rot, center = phase_errors(record, 1)
    assert rot == pytest.approx(2.0, abs=1e-9) and center == pytest.approx(1.0, abs=1e-9)


def test_recall_counts_failed_and_missing_phase_as_misses():
    gt = pose()
    records = [
        make_record("a", {1: pose((1.5, 0, 0)), 2: pose((0.5, 0, 0))}, gt),  # phase 1 hit at 2deg only
        make_record("b", {1: pose((0, 0, 0), (25.0, 0, 0)), 2: pose((0, 0, 0), (5.0, 0, 0))}, gt),
        make_record("c", {1: pose((0.2, 0, 0))}, gt),  # no phase 2: a miss there
        make_record("d", {}, gt, status="failed", error="boom", failed_stage="retrieval"),
    ]
    assert recall(records, 1, 2.0, 20.0) == pytest.approx(2 / 4)
    assert recall(records, 1, 1.0, 10.0) == pytest.approx(1 / 4)
    assert recall(records, 2, 2.0, 20.0) == pytest.approx(2 / 4)
    assert recall(records, 2, 1.0, 10.0) == pytest.approx(2 / 4)
    assert recall(records, 2, 0.1, 0.2) == 0.0


def test_phases_completed_before_a_failure_count():
    gt = pose()
    failed_in_refine = make_record("a", {1: pose((0.5, 0, 0)), 2: pose((0.05, 0, 0))}, gt, status="failed",
                                   failed_stage="refine", error="RuntimeError: NaN loss")
    ok = make_record("b", {1: pose((0.5, 0, 0)), 2: pose((0.5, 0, 0)), 3: pose((0.01, 0, 0))}, gt)
    assert recall([failed_in_refine, ok], 1, 1.0, 10.0) == 1.0
    assert recall([failed_in_refine, ok], 2, 0.1, 0.2) == 0.5
    assert recall([failed_in_refine, ok], 3, 0.1, 0.2) == 0.5  # no phase 3: a miss


def test_recall_thresholds_are_strict_and_nan_without_ground_truth():
    gt = pose()
    records = [make_record("a", {1: pose((0, 0, 0), (20.0, 0, 0))}, gt)]
    assert recall(records, 1, 2.0, 20.0) == 0.0  # exactly at the threshold is a miss
    assert recall(records, 1, 2.0, 20.001) == 1.0
    no_gt = [make_record("x", {1: pose()})]
    assert math.isnan(recall(no_gt, 1, 2.0, 20.0))


def test_recall_rotation_threshold_is_strict():
    """A record whose rotation error is exactly the threshold is a miss, the next float above it a hit."""
    gt = pose()
    records = [make_record("a", {1: pose((0.0, 2.0, 0.0), (0.0, 0.0, 1.0))}, gt)]
    rot, center = phase_errors(records[0], 1)
    assert rot == pytest.approx(2.0, abs=1e-9) and center == pytest.approx(1.0, abs=1e-9)
    assert recall(records, 1, rot, 20.0) == 0.0  # exactly at the rotation threshold, centre well inside
    assert recall(records, 1, math.nextafter(rot, math.inf), 20.0) == 1.0
