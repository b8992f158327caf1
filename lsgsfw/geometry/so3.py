"""Rotations: so(3) exp/log, quaternions (wxyz) and slerp. Batched over leading dims."""

from __future__ import annotations


import torch


def hat(phi: torch.Tensor) -> torch.Tensor:
    """Skew-symmetric matrices ``[..., 3, 3]`` of vectors ``phi`` ``[..., 3]``."""
    x, y, z = phi.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*phi.shape[:-1], 3, 3)


def so3_exp(phi: torch.Tensor) -> torch.Tensor:
    """Rodrigues: rotation matrices ``[..., 3, 3]`` from axis-angle vectors ``[..., 3]``.

    Uses the Taylor expansion near zero so that it is smooth and differentiable at phi = 0.
    """
    theta2 = (phi * phi).sum(-1, keepdim=True)[..., None]  # [..., 1, 1]
    small = theta2 < 1e-8
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, one_minus_cos_over_theta2(theta))
    K = hat(phi)
    eye = torch.eye(3, dtype=phi.dtype, device=phi.device).expand_as(K)
    return eye + a * K + b * (K @ K)


def one_minus_cos_over_theta2(theta: torch.Tensor) -> torch.Tensor:
    """``(1 - cos t) / t^2`` as ``0.5 * (sin(t/2) / (t/2))^2``, which does not cancel for small ``t``.

    (``1 - cos t`` loses all digits in float32 below t ~ 1e-3; the half-angle form keeps them.)
    """
    half = 0.5 * theta
    return 0.5 * (torch.sin(half) / half) ** 2


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """Axis-angle vectors ``[..., 3]`` of rotation matrices ``[..., 3, 3]`` (angle in [0, pi])."""
    quat = rotmat_to_quat(R)
    return quat_to_axis_angle(quat)


def quat_to_axis_angle(quat: torch.Tensor) -> torch.Tensor:
    """Axis-angle ``[..., 3]`` from wxyz quaternions ``[..., 4]`` (shortest rotation)."""
    quat = quat / quat.norm(dim=-1, keepdim=True)
    quat = torch.where(quat[..., :1] < 0, -quat, quat)
    w, xyz = quat[..., 0], quat[..., 1:]
    s = xyz.norm(dim=-1)
    angle = 2.0 * torch.atan2(s, w)
    # angle / sin(angle / 2) = 2 atan(s / w) / s, with the series (2 / w) (1 - s^2 / (3 w^2)) near zero
    small = s < 1e-6
    factor = torch.where(small, 2.0 / w.clamp_min(1e-12) * (1.0 - s * s / (3.0 * w.clamp_min(1e-12) ** 2)),
                         angle / torch.where(small, torch.ones_like(s), s))
    return xyz * factor[..., None]


def quat_to_rotmat(quat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``[..., 3, 3]`` from wxyz quaternions ``[..., 4]`` (normalised first)."""
    q = quat / quat.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def rotmat_to_quat(R: torch.Tensor) -> torch.Tensor:
    """wxyz quaternions ``[..., 4]`` with w >= 0 from rotation matrices ``[..., 3, 3]``.

    Picks the numerically best of the four Shepperd branches per matrix, so 180 deg rotations
    are exact.
    """
    m = R
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = torch.stack(
        [
            torch.stack([1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )  # [..., 4, 4]: row i is 4 * q_i * q
    diag = torch.stack([1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = diag.argmax(-1)  # [...]
    row = torch.gather(candidates, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = row / row.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quat_slerp(q0: torch.Tensor, q1: torch.Tensor, t: float | torch.Tensor) -> torch.Tensor:
    """Spherical linear interpolation of wxyz quaternions ``[..., 4]`` along the short arc."""
    q0 = q0 / q0.norm(dim=-1, keepdim=True)
    q1 = q1 / q1.norm(dim=-1, keepdim=True)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    t = torch.as_tensor(t, dtype=q0.dtype, device=q0.device)
    omega = torch.acos(dot)
    sin_omega = torch.sin(omega)
    near = sin_omega < 1e-6
    w0 = torch.where(near, 1 - t, torch.sin((1 - t) * omega) / torch.where(near, torch.ones_like(sin_omega), sin_omega))
    w1 = torch.where(near, t * torch.ones_like(omega), torch.sin(t * omega) / torch.where(near, torch.ones_like(sin_omega), sin_omega))
    q = w0 * q0 + w1 * q1
    return q / q.norm(dim=-1, keepdim=True)


def rotation_angle_deg(R: torch.Tensor) -> torch.Tensor:
    """Rotation angle in degrees ``[...]`` of rotation matrices ``[..., 3, 3]``.

    Computed from the quaternion (atan2), which is accurate at 0 and at 180 deg, unlike acos of the trace.
    """
    q = rotmat_to_quat(R)
    return torch.rad2deg(2.0 * torch.atan2(q[..., 1:].norm(dim=-1), q[..., 0].abs()))


__all__ = [
    "hat", "so3_exp", "so3_log", "quat_to_rotmat", "rotmat_to_quat", "quat_to_axis_angle",
    "quat_slerp", "rotation_angle_deg",
]
