"""EWA projection of (pose, Gaussian) rows to screen-space ellipses, with a hand-written backward.

Forward, per row (``W, t``: the row's pose; ``m, q, s, o``: its Gaussian)::

    p = W m + t = (x, y, z)           r = 1 / z
    ux = clamp(x r), uy = clamp(y r)  (the x/z, y/z limits of Intrinsics.limits)
    T0 = fx r (W0 - ux W2)            T1 = fy r (W1 - uy W2)      (T = J W, rows of [2, 3])
    A = T rot(q) diag(s)              cov = A A^T + eps I         conic = cov^-1 as (a, b, c)
    u = fx x r + cx, v = fy y r + cy  opacity = o [* sqrt(det(A A^T) / det(cov)) if antialiased]

Autograd through these ~80 small ops cost about as much as the compositing on small images; the
backward below is the chain rule of the same formulas, written out once (gsplat does the same in
its projection kernels). :func:`projection_reference` is the autograd version, kept as the test oracle.
"""

from __future__ import annotations

import torch

from lsgsfw.geometry import quat_to_rotmat


def _inverse_2x2_backward(a, b, c, ga, gb, gc):
    """Gradient w.r.t. (cov_xx, cov_xy, cov_yy) of conic = (a, b, c) = inverse of the symmetric cov.

    dL/dcov = -Q G Q with Q = [[a, b], [b, c]] and G = [[ga, gb/2], [gb/2, gc]]; cov_xy is both
    off-diagonal entries, so its gradient is twice the (0, 1) entry.
    """
    h = 0.5 * gb
    d_xx = -(a * a * ga + 2.0 * a * b * h + b * b * gc)
    d_xy = -2.0 * (a * b * ga + (a * c + b * b) * h + b * c * gc)
    d_yy = -(b * b * ga + 2.0 * b * c * h + c * c * gc)
    return d_xx, d_xy, d_yy


def _row_norm(rows: torch.Tensor) -> torch.Tensor:
    """Euclidean norm ``[M]`` over the rows ``[k, M]`` (``norm(dim=0)`` is ~100x slower for 4 rows)."""
    return (rows * rows).sum(0).sqrt()


def _rotation_rows(quats: torch.Tensor) -> torch.Tensor:
    """``[3, 3, M]`` rotation matrices of the wxyz quaternion rows ``quats [4, M]`` (normalised first),
    the same as ``lsgsfw.geometry.quat_to_rotmat`` in attribute-major layout."""
    w, x, y, z = quats * _row_norm(quats).reciprocal()
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ])


def _quat_backward(quats, d_rot):
    """Gradient ``[4, M]`` w.r.t. the unnormalised wxyz ``quats [4, M]`` of :func:`_rotation_rows`, from ``d_rot [3, 3, M]``."""
    norm = _row_norm(quats)
    qn = quats / norm
    w, x, y, z = qn
    g00, g01, g02, g10, g11, g12, g20, g21, g22 = d_rot.reshape(9, -1)
    d_w = 2.0 * (-z * g01 + y * g02 + z * g10 - x * g12 - y * g20 + x * g21)
    d_x = 2.0 * (y * g01 + z * g02 + y * g10 - 2.0 * x * g11 - w * g12 + z * g20 + w * g21 - 2.0 * x * g22)
    d_y = 2.0 * (-2.0 * y * g00 + x * g01 + w * g02 + x * g10 + z * g12 - w * g20 + z * g21 - 2.0 * y * g22)
    d_z = 2.0 * (-2.0 * z * g00 - w * g01 + x * g02 + w * g10 - 2.0 * z * g11 + y * g12 + x * g20 + y * g21)
    d_qn = torch.stack([d_w, d_x, d_y, d_z])
    return (d_qn - qn * (qn * d_qn).sum(0, keepdim=True)) / norm


class ProjectRows(torch.autograd.Function):
    """Rows ``M`` -> (means2d ``[2, M]``, conics ``[3, M]``, depths ``[M]``, opacities ``[M]``), and
    without gradient the 2D covariance diagonal ``[2, M]`` (for the extents) and ``ok [M]`` (in depth,
    positive determinant).

    Everything is attribute-major (one contiguous row per component): for ~10^4 rows a row op is
    a few microseconds, while a batched product of ``[M, 2, 3] x [M, 3, 3]`` matrices costs ~250 us.
    Inputs: ``means [3, M]``, ``quats [4, M]``, ``scales [3, M]``, ``opacities [M]``, ``rotations
    [9, M]`` (row-major entries of each row's world-to-camera rotation) and ``translations [3, M]``,
    then the constants ``(fx, fy, cx, cy)``, ``limits`` (Intrinsics.limits), ``near``, ``far``,
    ``eps2d``, ``antialiased``. Rows outside ``(near, far)`` or with a non-positive determinant
    get finite placeholder values (the caller drops them) and no gradient.
    """

    @staticmethod
    def forward(ctx, means, quats, scales, opacities, rotations, translations, focal, limits, near, far, eps2d, antialiased):
        fx, fy, cx, cy = focal
        lx_max, lx_min, ly_max, ly_min = limits
        W = rotations.unflatten(0, (3, 3))  # [3, 3, M]
        p = (W * means[None]).sum(1) + translations  # [3, M]
        x, y, z = p
        in_depth = (z > near) & (z < far)
        r = torch.where(in_depth, z, torch.ones_like(z)).reciprocal()
        ux_raw, uy_raw = x * r, y * r
        ux, uy = ux_raw.clamp(lx_min, lx_max), uy_raw.clamp(ly_min, ly_max)
        T = torch.stack([(fx * r) * (W[0] - ux * W[2]), (fy * r) * (W[1] - uy * W[2])])  # [2, 3, M] = J W
        rot = _rotation_rows(quats)
        Mq = rot * scales[None]  # [3, 3, M], columns scaled
        A = (T[:, :, None] * Mq[None]).sum(1)  # [2, 3, M] = T Mq
        A0, A1 = A
        raw_xx, raw_xy, raw_yy = (A0 * A0).sum(0), (A0 * A1).sum(0), (A1 * A1).sum(0)
        cxx, cyy = raw_xx + eps2d, raw_yy + eps2d
        det = cxx * cyy - raw_xy * raw_xy
        ok = in_depth & (det > 0)
        inv_det = torch.where(ok, det, torch.ones_like(det)).reciprocal()
        a, b, c = cyy * inv_det, -raw_xy * inv_det, cxx * inv_det
        opac = opacities
        ratio = None
        if antialiased:
            ratio = ((raw_xx * raw_yy - raw_xy * raw_xy) * inv_det).clamp_min(0.0)
            opac = opacities * ratio.sqrt()
        means2d = torch.stack([fx * ux_raw + cx, fy * uy_raw + cy])
        depths = torch.where(in_depth, z, torch.ones_like(z))
        if any(ctx.needs_input_grad[:6]):
            ctx.save_for_backward(means, quats, scales, opacities, rotations, p, r, ux, uy, T, rot, Mq, A, a, b, c, inv_det,
                                  ok, in_depth, ux_raw, uy_raw, cxx, cyy, raw_xy, *(() if ratio is None else (ratio,)))
            ctx.constants = (fx, fy, limits, eps2d, antialiased)
        cov_diag = torch.stack([cxx, cyy])
        ctx.mark_non_differentiable(cov_diag, ok)
        return means2d, torch.stack([a, b, c]), depths, opac, cov_diag, ok

    @staticmethod
    def backward(ctx, g_means2d, g_conics, g_depths, g_opac, _g_cov_diag, _g_ok):
        (means, quats, scales, opacities, rotations, p, r, ux, uy, T, rot, Mq, A, a, b, c, inv_det,
         ok, in_depth, ux_raw, uy_raw, cxx, cyy, raw_xy, *rest) = ctx.saved_tensors
        fx, fy, (lx_max, lx_min, ly_max, ly_min), eps2d, antialiased = ctx.constants
        x, y, _ = p
        ga, gb, gc = g_conics * ok.to(p.dtype)
        d_xx, d_xy, d_yy = _inverse_2x2_backward(a, b, c, ga, gb, gc)
        d_opacities = g_opac
        if antialiased:
            (ratio,) = rest
            root = ratio.sqrt()
            d_opacities = g_opac * root
            positive = ok & (ratio > 0)
            d_ratio = torch.where(positive, g_opac * opacities * 0.5 / torch.where(positive, root, torch.ones_like(root)), torch.zeros_like(root))
            det_raw = (cxx - eps2d) * (cyy - eps2d) - raw_xy * raw_xy
            # ratio = det_raw / det: d/dcxx = ((cyy - eps) det - det_raw cyy) / det^2, same for cyy, and for cxy
            # -2 cxy (det - det_raw) / det^2; with 1/det = inv_det and det_raw / det = ratio (unclamped)
            ratio_raw = det_raw * inv_det
            d_xx = d_xx + d_ratio * ((cyy - eps2d) - ratio_raw * cyy) * inv_det
            d_yy = d_yy + d_ratio * ((cxx - eps2d) - ratio_raw * cxx) * inv_det
            d_xy = d_xy - d_ratio * 2.0 * raw_xy * (1.0 - ratio_raw) * inv_det
        A0, A1 = A
        d_A = torch.stack([2.0 * d_xx * A0 + d_xy * A1, d_xy * A0 + 2.0 * d_yy * A1])  # [2, 3, M]
        d_T = (d_A[:, None] * Mq[None]).sum(2)  # [2, 3, M]: d_T[i, k] = sum_j d_A[i, j] Mq[k, j]
        d_scales = d_quats = None
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:  # skipped for pose-only gradients (the refiner)
            d_Mq = (T[:, :, None] * d_A[:, None]).sum(0)  # [3, 3, M]: d_Mq[k, j] = sum_i T[i, k] d_A[i, j]
            d_scales = (d_Mq * rot).sum(0)
            d_quats = _quat_backward(quats, d_Mq * scales[None])
        # T0 = fx r (W0 - ux W2), T1 = fy r (W1 - uy W2)
        W = rotations.unflatten(0, (3, 3))
        W0, W1, W2 = W
        dT0, dT1 = d_T
        fr, gr = fx * r, fy * r
        d_W = torch.stack([fr * dT0, gr * dT1, -(fr * ux) * dT0 - (gr * uy) * dT1])  # [3, 3, M]
        d_r = fx * ((W0 - ux * W2) * dT0).sum(0) + fy * ((W1 - uy * W2) * dT1).sum(0)
        d_ux = -fr * (W2 * dT0).sum(0)
        d_uy = -gr * (W2 * dT1).sum(0)
        # the clamp passes the gradient inside the limits only
        d_ux = torch.where((ux_raw >= lx_min) & (ux_raw <= lx_max), d_ux, torch.zeros_like(d_ux))
        d_uy = torch.where((uy_raw >= ly_min) & (uy_raw <= ly_max), d_uy, torch.zeros_like(d_uy))
        # means2d = (fx x r + cx, fy y r + cy): same ux_raw, uy_raw without the clamp
        d_ux = d_ux + fx * g_means2d[0]
        d_uy = d_uy + fy * g_means2d[1]
        d_r = d_r + x * d_ux + y * d_uy
        d_z = torch.where(in_depth, g_depths - r * r * d_r, torch.zeros_like(d_r))
        d_p = torch.stack([r * d_ux, r * d_uy, d_z]) * in_depth.to(p.dtype)  # [3, M]
        d_means = (W * d_p[:, None]).sum(0) if ctx.needs_input_grad[0] else None
        d_W = d_W + d_p[:, None] * means[None]
        return d_means, d_quats, d_scales, d_opacities, d_W.flatten(0, 1), d_p, None, None, None, None, None, None


def projection_reference(means, quats, scales, opacities, rotations, translations, focal, limits, near, far, eps2d, antialiased):
    """The same outputs as :class:`ProjectRows` (same attribute-major layout) by plain autograd
    through the textbook ``[M, 3, 3]`` formulas: the oracle of its forward and backward."""
    fx, fy, cx, cy = focal
    lx_max, lx_min, ly_max, ly_min = limits
    rotations = rotations.t().reshape(-1, 3, 3)
    p = (rotations @ means.t()[:, :, None])[..., 0] + translations.t()
    x, y, z = p.unbind(-1)
    in_depth = (z > near) & (z < far)
    z = torch.where(in_depth, z, torch.ones_like(z))
    tx = z * (x / z).clamp(lx_min, lx_max)
    ty = z * (y / z).clamp(ly_min, ly_max)
    zero = torch.zeros_like(z)
    J = torch.stack([fx / z, zero, -fx * tx / (z * z), zero, fy / z, -fy * ty / (z * z)], -1).reshape(-1, 2, 3)
    A = J @ rotations @ (quat_to_rotmat(quats.t()) * scales.t()[:, None, :])
    cov_xx = (A[:, 0] * A[:, 0]).sum(-1)
    cov_xy = (A[:, 0] * A[:, 1]).sum(-1)
    cov_yy = (A[:, 1] * A[:, 1]).sum(-1)
    det_raw = cov_xx * cov_yy - cov_xy * cov_xy
    cov_xx, cov_yy = cov_xx + eps2d, cov_yy + eps2d
    det = cov_xx * cov_yy - cov_xy * cov_xy
    det = torch.where(in_depth & (det > 0), det, torch.ones_like(det))
    conics = torch.stack([cov_yy / det, -cov_xy / det, cov_xx / det])
    opac = opacities * (det_raw / det).clamp_min(0.0).sqrt() if antialiased else opacities
    return torch.stack([fx * x / z + cx, fy * y / z + cy]), conics, z, opac
