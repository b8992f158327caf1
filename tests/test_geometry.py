"""Geometry: so(3)/se(3) maps, quaternions, slerp, pose midpoints, pose errors, look_at."""

from __future__ import annotations

import math

import pytest
import torch

from lsgsfw.geometry import (
    apply_increment,
    camera_center,
    center_error,
    hat,
    invert_pose,
    look_at,
    make_pose,
    pose_from_qvec_tvec,
    pose_from_rotation_center,
    pose_midpoint,
    pose_to_qvec_tvec,
    quat_slerp,
    quat_to_axis_angle,
    quat_to_rotmat,
    rotation_angle_deg,
    rotation_error_deg,
    rotmat_to_quat,
    se3_exp,
    so3_exp,
    so3_log,
)

F64 = torch.float64


def _random_axis_angles(n: int, max_angle: float = math.pi * 0.999, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    axes = torch.randn(n, 3, generator=g, dtype=F64)
    axes = axes / axes.norm(dim=-1, keepdim=True)
    angles = torch.rand(n, 1, generator=g, dtype=F64) * max_angle
    return axes * angles


def _random_rotations(n: int, seed: int = 0) -> torch.Tensor:
    return so3_exp(_random_axis_angles(n, seed=seed))


def _assert_rotation(R: torch.Tensor) -> None:
    eye = torch.eye(3, dtype=R.dtype).expand_as(R)
    torch.testing.assert_close(R @ R.transpose(-1, -2), eye, atol=1e-10, rtol=0)
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(R.shape[:-2], dtype=R.dtype))


# ---- so(3) --------------------------------------------------------------------------------------


def test_so3_exp_matches_matrix_exp():
    phi = _random_axis_angles(64)
    torch.testing.assert_close(so3_exp(phi), torch.matrix_exp(hat(phi)))
    _assert_rotation(so3_exp(phi))


def test_so3_exp_log_round_trip():
    phi = _random_axis_angles(200)
    torch.testing.assert_close(so3_log(so3_exp(phi)), phi, atol=1e-9, rtol=0)
    R = _random_rotations(50, seed=1)
    torch.testing.assert_close(so3_exp(so3_log(R)), R, atol=1e-10, rtol=0)


@pytest.mark.parametrize("scale", [0.0, 1e-12, 1e-8, 1e-5, 1e-3])
def test_so3_small_angles(scale):
    phi = torch.tensor([[0.3, -0.5, 0.8]], dtype=F64) * scale
    torch.testing.assert_close(so3_exp(phi), torch.matrix_exp(hat(phi)), atol=1e-15, rtol=0)
    torch.testing.assert_close(so3_log(so3_exp(phi)), phi, atol=1e-15, rtol=1e-6)


def test_so3_exp_differentiable_at_zero():
    phi = torch.zeros(3, dtype=F64, requires_grad=True)
    R = so3_exp(phi)
    (grad,) = torch.autograd.grad(R[1, 0], phi)  # dR/dphi_z at 0 is the generator: R[1, 0] = phi_z
    assert torch.isfinite(grad).all()
    torch.testing.assert_close(grad, torch.tensor([0.0, 0.0, 1.0], dtype=F64))


@pytest.mark.parametrize("axis", [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 1.0, 0], [1.0, -2.0, 3.0]])
def test_180_degree_rotations(axis):
    axis = torch.tensor(axis, dtype=F64)
    axis = axis / axis.norm()
    R = so3_exp(axis * math.pi)
    _assert_rotation(R)
    phi = so3_log(R)
    assert phi.norm().item() == pytest.approx(math.pi, abs=1e-9)
    # the axis is defined up to sign at 180 deg
    assert abs(float(phi @ axis)) == pytest.approx(math.pi, abs=1e-9)
    torch.testing.assert_close(so3_exp(phi), R, atol=1e-12, rtol=0)
    assert rotation_angle_deg(R).item() == pytest.approx(180.0, abs=1e-9)


def test_quaternion_matrix_round_trip():
    g = torch.Generator().manual_seed(3)
    q = torch.randn(100, 4, generator=g, dtype=F64)
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[:, :1] < 0, -q, q)
    R = quat_to_rotmat(q)
    _assert_rotation(R)
    torch.testing.assert_close(rotmat_to_quat(R), q, atol=1e-12, rtol=0)
    R2 = _random_rotations(50, seed=4)
    torch.testing.assert_close(quat_to_rotmat(rotmat_to_quat(R2)), R2, atol=1e-12, rtol=0)
    assert (rotmat_to_quat(R2)[:, 0] >= 0).all()


def test_quaternion_hand_cases():
    # 90 deg about z: wxyz = (cos 45, 0, 0, sin 45), maps x to y
    q = torch.tensor([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], dtype=F64)
    R = quat_to_rotmat(q)
    torch.testing.assert_close(R @ torch.tensor([1.0, 0, 0], dtype=F64), torch.tensor([0, 1.0, 0], dtype=F64))
    torch.testing.assert_close(quat_to_axis_angle(q), torch.tensor([0, 0, math.pi / 2], dtype=F64))
    # unnormalised quaternions are normalised; q and -q are the same rotation
    torch.testing.assert_close(quat_to_rotmat(3 * q), R)
    torch.testing.assert_close(quat_to_rotmat(-q), R)
    # 180 deg about x: w = 0
    torch.testing.assert_close(rotmat_to_quat(torch.diag(torch.tensor([1.0, -1, -1], dtype=F64))).abs(),
                               torch.tensor([0, 1.0, 0, 0], dtype=F64))


def test_quat_to_axis_angle_near_identity():
    for s in (1e-9, 1e-7, 1e-5):
        phi = torch.tensor([s, -2 * s, 0.5 * s], dtype=F64)
        q = rotmat_to_quat(so3_exp(phi))
        torch.testing.assert_close(quat_to_axis_angle(q), phi, atol=1e-18, rtol=1e-7)


# ---- slerp --------------------------------------------------------------------------------------


def test_slerp_endpoints_and_midpoint():
    R0, R1 = _random_rotations(2, seed=5)
    q0, q1 = rotmat_to_quat(R0), rotmat_to_quat(R1)
    torch.testing.assert_close(quat_to_rotmat(quat_slerp(q0, q1, 0.0)), R0)
    torch.testing.assert_close(quat_to_rotmat(quat_slerp(q0, q1, 1.0)), R1)
    mid = quat_to_rotmat(quat_slerp(q0, q1, 0.5))
    # the midpoint is half way along the geodesic: equal angles to both ends, half the total
    total = rotation_angle_deg(R1 @ R0.T).item()
    assert rotation_angle_deg(mid @ R0.T).item() == pytest.approx(total / 2, abs=1e-9)
    assert rotation_angle_deg(R1 @ mid.T).item() == pytest.approx(total / 2, abs=1e-9)


def test_slerp_hand_case_and_short_arc():
    q0 = torch.tensor([1.0, 0, 0, 0], dtype=F64)
    q1 = torch.tensor([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], dtype=F64)  # 90 deg about z
    expected = torch.tensor([math.cos(math.pi / 8), 0, 0, math.sin(math.pi / 8)], dtype=F64)  # 45 deg
    torch.testing.assert_close(quat_slerp(q0, q1, 0.5), expected)
    torch.testing.assert_close(quat_slerp(q0, -q1, 0.5), expected)  # -q1 is the same rotation: short arc
    torch.testing.assert_close(quat_slerp(q0, q0, 0.3), q0)  # identical inputs: no 0/0


# ---- se(3) --------------------------------------------------------------------------------------


def _twist_matrix(xi: torch.Tensor) -> torch.Tensor:
    """4x4 matrix [[hat(phi), rho], [0, 0]] of twists [..., 6] = (rho, phi)."""
    m = torch.zeros(*xi.shape[:-1], 4, 4, dtype=xi.dtype)
    m[..., :3, :3] = hat(xi[..., 3:])
    m[..., :3, 3] = xi[..., :3]
    return m


def test_se3_exp_matches_matrix_exp():
    g = torch.Generator().manual_seed(6)
    rho = torch.randn(64, 3, generator=g, dtype=F64) * 2
    xi = torch.cat([rho, _random_axis_angles(64, seed=6)], -1)
    torch.testing.assert_close(se3_exp(xi), torch.matrix_exp(_twist_matrix(xi)), atol=1e-10, rtol=0)


@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-5, 1e-3])
def test_se3_exp_small_rotations(scale):
    xi = torch.tensor([0.4, -1.0, 2.0, 0.3 * scale, 0.2 * scale, -0.5 * scale], dtype=F64)
    torch.testing.assert_close(se3_exp(xi), torch.matrix_exp(_twist_matrix(xi)), atol=1e-14, rtol=0)


@pytest.mark.parametrize("scale", [1e-4, 3e-4, 1e-3, 1e-2, 0.3])
def test_se3_exp_float32_is_accurate(scale):
    """(1 - cos t) / t^2 cancels in float32 for small t; the half-angle form must be used."""
    xi = torch.tensor([0.4, -1.0, 2.0, 0.3 * scale, 0.2 * scale, -0.5 * scale], dtype=F64)
    reference = torch.matrix_exp(_twist_matrix(xi))
    torch.testing.assert_close(se3_exp(xi.float()).double(), reference, atol=5e-7, rtol=0)
    torch.testing.assert_close(so3_exp(xi[3:].float()).double(), reference[:3, :3], atol=2e-7, rtol=0)


def test_apply_increment_rotates_about_camera_axes():
    pose = look_at(torch.tensor([1.0, -3.0, 2.0]), torch.zeros(3))
    xi = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.0, 0.1], dtype=F64)  # roll about the optical axis
    new = apply_increment(xi, pose)
    # a left-multiplied rotation turns the camera about its own centre; a roll keeps the optical axis
    torch.testing.assert_close(camera_center(new), camera_center(pose))
    torch.testing.assert_close(new[2, :3], pose[2, :3])
    assert rotation_error_deg(new, pose).item() == pytest.approx(math.degrees(0.1), abs=1e-9)


# ---- poses --------------------------------------------------------------------------------------


def test_qvec_tvec_round_trip_and_inverse():
    R = _random_rotations(1, seed=7)[0]
    pose = make_pose(R, torch.tensor([1.0, -2.0, 0.5], dtype=F64))
    qvec, tvec = pose_to_qvec_tvec(pose)
    assert qvec[0] >= 0
    torch.testing.assert_close(pose_from_qvec_tvec(qvec, tvec), pose)
    torch.testing.assert_close(invert_pose(pose) @ pose, torch.eye(4, dtype=F64))
    center = camera_center(pose)
    torch.testing.assert_close(pose_from_rotation_center(R, center), pose)
    torch.testing.assert_close(invert_pose(pose)[:3, 3], center)


def test_pose_midpoint():
    a = look_at(torch.tensor([0.0, -4.0, 1.0]), torch.zeros(3))
    b = look_at(torch.tensor([4.0, 0.0, 3.0]), torch.zeros(3))
    mid = pose_midpoint(a, b)
    torch.testing.assert_close(camera_center(mid), torch.tensor([2.0, -2.0, 2.0], dtype=F64))
    total = rotation_error_deg(a, b).item()
    assert rotation_error_deg(mid, a).item() == pytest.approx(total / 2, abs=1e-9)
    assert rotation_error_deg(mid, b).item() == pytest.approx(total / 2, abs=1e-9)
    torch.testing.assert_close(pose_midpoint(a, b, 0.0), a)
    torch.testing.assert_close(pose_midpoint(a, b, 1.0), b)
    torch.testing.assert_close(pose_midpoint(a, a), a)


def test_pose_errors_hand_cases():
    pose = look_at(torch.tensor([1.0, 2.0, 3.0]), torch.zeros(3))
    assert rotation_error_deg(pose, pose).item() == pytest.approx(0.0, abs=1e-6)
    assert center_error(pose, pose).item() == pytest.approx(0.0, abs=1e-12)
    # turned by 180 deg about the optical axis, same centre
    flipped = make_pose(torch.diag(torch.tensor([-1.0, -1.0, 1.0], dtype=F64)), torch.zeros(3, dtype=F64)) @ pose
    assert rotation_error_deg(flipped, pose).item() == pytest.approx(180.0, abs=1e-9)
    assert center_error(flipped, pose).item() == pytest.approx(0.0, abs=1e-12)
    # 10 deg about y, centre moved by (3, 4, 0): 10 deg and 5 units
    R = so3_exp(torch.tensor([0.0, math.radians(10.0), 0.0], dtype=F64))
    other = pose_from_rotation_center(R @ pose[:3, :3], camera_center(pose) + torch.tensor([3.0, 4.0, 0.0], dtype=F64))
    assert rotation_error_deg(other, pose).item() == pytest.approx(10.0, abs=1e-9)
    assert center_error(other, pose).item() == pytest.approx(5.0, abs=1e-12)
    assert rotation_error_deg(torch.stack([pose, other]), torch.stack([pose, pose])).shape == (2,)


def test_rotation_error_small_angles_are_accurate():
    pose = look_at(torch.tensor([1.0, 2.0, 3.0]), torch.zeros(3))
    for degrees in (1e-4, 1e-2, 0.1):  # the paper's results are at 0.01 deg
        R = so3_exp(torch.tensor([math.radians(degrees), 0.0, 0.0], dtype=F64))
        est = make_pose(R, torch.zeros(3, dtype=F64)) @ pose
        assert rotation_error_deg(est, pose).item() == pytest.approx(degrees, rel=1e-6)


def test_look_at_orientation():
    """OpenCV axes: the target is straight ahead (+z), world up is image up (-y), right is +x."""
    center = torch.tensor([0.0, -4.0, 1.0], dtype=F64)
    pose = look_at(center, torch.tensor([0.0, 0.0, 1.0]))
    to_cam = lambda p: pose[:3, :3] @ torch.tensor(p, dtype=F64) + pose[:3, 3]
    torch.testing.assert_close(to_cam([0.0, 0.0, 1.0]), torch.tensor([0.0, 0.0, 4.0], dtype=F64))
    assert to_cam([0.0, 0.0, 2.0])[1] < 0  # above the target: upper half of the image
    assert to_cam([1.0, 0.0, 1.0])[0] > 0  # world +x is to the right when looking along +y
    torch.testing.assert_close(camera_center(pose), center)
    _assert_rotation(pose[:3, :3])
    # looking straight down with up = +y: +y world is the top of the image
    nadir = look_at(torch.tensor([0.0, 0.0, 3.0]), torch.zeros(3), up=torch.tensor([0.0, 1.0, 0.0]))
    assert (nadir[:3, :3] @ torch.tensor([0.0, 1.0, 0.0], dtype=F64))[1] < 0
    # looking along up: still a valid rotation
    _assert_rotation(look_at(torch.tensor([0.0, 0.0, 3.0]), torch.zeros(3))[:3, :3])


def test_project_to_pixels_inverts_pixel_rays_and_marks_points_behind():
    from lsgsfw.geometry.projection import pixel_ray_camera, project_to_pixels
    from lsgsfw.types import Camera

    camera = Camera.from_fxfycxcy(64, 48, 50.0, 55.0, 31.0, 25.0)
    pixels = torch.tensor([[0.5, 0.5], [31.0, 25.0], [63.5, 47.5]], dtype=torch.float64)
    points = pixel_ray_camera(pixels, camera) * torch.tensor([[2.0], [5.0], [0.5]], dtype=torch.float64)
    u, v, in_front = project_to_pixels(points, camera)
    assert torch.allclose(torch.stack([u, v], -1), pixels) and in_front.all()
    behind = torch.tensor([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    u, v, in_front = project_to_pixels(behind, camera)
    assert not in_front.any() and torch.isfinite(u).all() and torch.isfinite(v).all()
