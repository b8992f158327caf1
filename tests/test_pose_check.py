"""lsgsfw.pose_check: the chi2 of a pose against correspondences, and the pull-back that keeps what they leave open."""

from __future__ import annotations

import math

import pytest
import torch

from lsgsfw.geometry import look_at, rotation_error_deg, se3_exp
from lsgsfw.pose_check import MIN_CORRESPONDENCES, PoseCheck
from lsgsfw.types import Camera

CAMERA = Camera.from_fxfycxcy(320, 240, 300.0, 300.0, 160.0, 120.0)


def _truth() -> torch.Tensor:
    return look_at(torch.tensor([3.0, -2.0, 90.0]), torch.tensor([3.0, -2.0, 0.0]), up=torch.tensor([0.0, 1.0, 0.0])).double()


def _check(noise_px: float = 0.5, count: int = 300, seed: int = 0) -> PoseCheck:
    """Correspondences of a hilly ground seen from 90 m, the pixels with Gaussian noise; the check's
    best pose is the truth (what an unbiased PnP would return, up to its noise)."""
    g = torch.Generator().manual_seed(seed)
    truth = _truth()
    xy = (torch.rand(count, 2, generator=g, dtype=torch.float64) - 0.5) * torch.tensor([90.0, 70.0]) + torch.tensor([3.0, -2.0])
    z = 5.0 * torch.sin(0.05 * xy[:, 0]) * torch.cos(0.04 * xy[:, 1])
    points = torch.cat([xy, z[:, None]], 1)
    in_camera = points @ truth[:3, :3].T + truth[:3, 3]
    pixels = torch.stack([CAMERA.fx * in_camera[:, 0] / in_camera[:, 2] + CAMERA.cx, CAMERA.fy * in_camera[:, 1] / in_camera[:, 2] + CAMERA.cy], -1)
    pixels = pixels + noise_px * torch.randn(count, 2, generator=g, dtype=torch.float64)
    return PoseCheck(points, pixels, CAMERA, truth)


def _moved(pose: torch.Tensor, xi: list[float]) -> torch.Tensor:
    return se3_exp(torch.tensor(xi, dtype=torch.float64)) @ pose


def test_chi2_is_zero_at_the_best_pose_and_grows_quadratically_away_from_it():
    check = _check()
    truth = _truth()
    assert check.chi2(truth) == pytest.approx(0.0, abs=1e-9)
    assert check.variance == pytest.approx(0.5**2 * 2, rel=0.2)  # two coordinates of noise 0.5 px per point
    shifted = [_moved(truth, [0.02 * s, 0.0, 0.0, 0.0, 0.0, 0.0]) for s in (1.0, 2.0)]  # 2 and 4 cm sideways
    assert check.chi2(shifted[1]) == pytest.approx(4.0 * check.chi2(shifted[0]), rel=0.05)


def test_an_accepted_pose_is_kept_and_a_rejected_one_pulled_back_to_the_threshold():
    check = _check()
    truth = _truth()
    near = _moved(truth, [0.002, 0.0, 0.0, 0.0, 0.0, 0.0])
    pose, kept, chi2 = check.pull_back(near, 16.8)
    assert kept == 1.0 and chi2 < 16.8 and torch.equal(pose, near.double())
    far = _moved(truth, [0.0, 0.0, 0.0, math.radians(0.3), 0.0, 0.0])  # 0.3 deg of roll: 1.6 px at f = 300
    pose, kept, chi2 = check.pull_back(far, 16.8)
    assert chi2 > 100 and 0.0 < kept < 1.0
    assert check.chi2(pose) == pytest.approx(16.8, rel=1e-3)
    assert float(rotation_error_deg(pose, truth)) == pytest.approx(kept * 0.3, rel=1e-3)  # on the geodesic


def test_a_move_along_the_tilt_shift_valley_costs_little_and_is_kept_longer():
    """A tilt with the sideways shift that undoes it over the ground: what correspondences on
    near-planar ground hardly fix. The pull-back keeps more of such a move than of a plain tilt."""
    check = _check()
    truth = _truth()
    tilt = math.radians(0.3)
    plain = _moved(truth, [0.0, 0.0, 0.0, 0.0, tilt, 0.0])
    valley = _moved(truth, [-90.0 * tilt, 0.0, 0.0, 0.0, tilt, 0.0])
    assert check.chi2(valley) < 0.1 * check.chi2(plain)
    assert check.pull_back(valley, 16.8)[1] > check.pull_back(plain, 16.8)[1]


def test_points_behind_a_pose_and_too_few_correspondences():
    check = _check()
    behind = _truth().clone()
    behind[2, 3] -= 200.0  # the camera moved 200 m up its optical axis' back: the ground is behind it
    assert math.isinf(check.chi2(behind))
    with pytest.raises(ValueError, match=f"at least {MIN_CORRESPONDENCES} correspondences"):
        PoseCheck(torch.zeros(5, 3, dtype=torch.float64), torch.zeros(5, 2, dtype=torch.float64), CAMERA, _truth())
