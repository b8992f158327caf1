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


def _quat_backward(quat, d_rot):
    """Gradient ``[M, 4]`` w.r.t. the unnormalised wxyz ``quat`` of ``quat_to_rotmat``, from ``d_rot [M, 3, 3]``."""
    norm = quat.norm(dim=-1, keepdim=True)
    qn = quat / norm
    w, x, y, z = qn.unbind(-1)
    g = d_rot.reshape(-1, 9)
    g00, g01, g02, g10, g11, g12, g20, g21, g22 = g.unbind(-1)
    d_w = 2.0 * (-z * g01 + y * g02 + z * g10 - x * g12 - y * g20 + x * g21)
    d_x = 2.0 * (y * g01 + z * g02 + y * g10 - 2.0 * x * g11 - w * g12 + z * g20 + w * g21 - 2.0 * x * g22)
    d_y = 2.0 * (-2.0 * y * g00 + x * g01 + w * g02 + x * g10 + z * g12 - w * g20 + z * g21 - 2.0 * y * g22)
    d_z = 2.0 * (-2.0 * z * g00 - w * g01 + x * g02 + w * g10 - 2.0 * z * g11 + y * g12 + x * g20 + y * g21)
    d_qn = torch.stack([d_w, d_x, d_y, d_z], -1)
    return (d_qn - qn * (qn * d_qn).sum(-1, keepdim=True)) / norm


class ProjectRows(torch.autograd.Function):
    """Rows ``[M]`` -> (means2d ``[M, 2]``, conics ``[M, 3]``, depths ``[M]``, opacities ``[M]``), and
    without gradient the 2D covariance diagonal ``[M, 2]`` (for the extents) and ``ok [M]`` (in depth,
    positive determinant).

    Inputs: ``means [M, 3]``, ``quats [M, 4]``, ``scales [M, 3]``, ``opacities [M]``, ``rotations
    [M, 3, 3]`` and ``translations [M, 3]`` of the rows' poses, then the constants
    ``(fx, fy, cx, cy)``, ``limits`` (Intrinsics.limits), ``near``, ``far``, ``eps2d``, ``antialiased``.
    Rows outside ``(near, far)`` or with a non-positive determinant get finite placeholder values
    (the caller drops them) and no gradient.
    """

    @staticmethod
    def forward(ctx, means, quats, scales, opacities, rotations, translations, focal, limits, near, far, eps2d, antialiased):
        fx, fy, cx, cy = focal
        lx_max, lx_min, ly_max, ly_min = limits
        p = torch.baddbmm(translations[:, :, None], rotations, means[:, :, None])[..., 0]  # [M, 3]
        x, y, z = p.unbind(-1)
        in_depth = (z > near) & (z < far)
        r = torch.where(in_depth, z, torch.ones_like(z)).reciprocal()
        ux_raw, uy_raw = x * r, y * r
        ux, uy = ux_raw.clamp(lx_min, lx_max), uy_raw.clamp(ly_min, ly_max)
        W0, W1, W2 = rotations.unbind(1)  # rows [M, 3]
        T0 = (fx * r)[:, None] * (W0 - ux[:, None] * W2)
        T1 = (fy * r)[:, None] * (W1 - uy[:, None] * W2)
        rot = quat_to_rotmat(quats)
        Mq = rot * scales[:, None, :]  # [M, 3, 3], columns scaled
        T = torch.stack([T0, T1], 1)  # [M, 2, 3]
        A = torch.bmm(T, Mq)  # [M, 2, 3]
        A0, A1 = A.unbind(1)
        raw_xx, raw_xy, raw_yy = (A0 * A0).sum(-1), (A0 * A1).sum(-1), (A1 * A1).sum(-1)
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
        means2d = torch.stack([fx * ux_raw + cx, fy * uy_raw + cy], -1)
        depths = torch.where(in_depth, z, torch.ones_like(z))
        if any(ctx.needs_input_grad[:6]):
            ctx.save_for_backward(means, quats, scales, opacities, rotations, p, r, ux, uy, T, rot, Mq, A, a, b, c, inv_det,
                                  ok, in_depth, ux_raw, uy_raw, cxx, cyy, raw_xy, *(() if ratio is None else (ratio,)))
            ctx.constants = (fx, fy, limits, eps2d, antialiased)
        cov_diag = torch.stack([cxx, cyy], -1)
        ctx.mark_non_differentiable(cov_diag, ok)
        return means2d, torch.stack([a, b, c], -1), depths, opac, cov_diag, ok

    @staticmethod
    def backward(ctx, g_means2d, g_conics, g_depths, g_opac, _g_cov_diag, _g_ok):
        (means, quats, scales, opacities, rotations, p, r, ux, uy, T, rot, Mq, A, a, b, c, inv_det,
         ok, in_depth, ux_raw, uy_raw, cxx, cyy, raw_xy, *rest) = ctx.saved_tensors
        fx, fy, (lx_max, lx_min, ly_max, ly_min), eps2d, antialiased = ctx.constants
        x, y, _ = p.unbind(-1)
        okf = ok.to(p.dtype)
        ga, gb, gc = (g_conics * okf[:, None]).unbind(-1)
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
        A0, A1 = A.unbind(1)
        d_A = torch.stack([2.0 * d_xx[:, None] * A0 + d_xy[:, None] * A1, d_xy[:, None] * A0 + 2.0 * d_yy[:, None] * A1], 1)  # [M, 2, 3]
        d_T = torch.bmm(d_A, Mq.transpose(1, 2))  # [M, 2, 3]
        d_scales = d_quats = None
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:  # skipped for pose-only gradients (the refiner)
            d_Mq = torch.bmm(T.transpose(1, 2), d_A)  # [M, 3, 3]
            d_scales = (d_Mq * rot).sum(1)
            d_quats = _quat_backward(quats, d_Mq * scales[:, None, :])
        # T0 = fx r (W0 - ux W2), T1 = fy r (W1 - uy W2)
        W0, W1, W2 = rotations.unbind(1)
        dT0, dT1 = d_T.unbind(1)
        d_W = torch.stack([(fx * r)[:, None] * dT0, (fy * r)[:, None] * dT1,
                           -(fx * r * ux)[:, None] * dT0 - (fy * r * uy)[:, None] * dT1], 1)  # [M, 3, 3]
        d_r = fx * ((W0 - ux[:, None] * W2) * dT0).sum(-1) + fy * ((W1 - uy[:, None] * W2) * dT1).sum(-1)
        d_ux = -fx * r * (W2 * dT0).sum(-1)
        d_uy = -fy * r * (W2 * dT1).sum(-1)
        # the clamp passes the gradient inside the limits only
        d_ux = torch.where((ux_raw >= lx_min) & (ux_raw <= lx_max), d_ux, torch.zeros_like(d_ux))
        d_uy = torch.where((uy_raw >= ly_min) & (uy_raw <= ly_max), d_uy, torch.zeros_like(d_uy))
        # means2d = (fx x r + cx, fy y r + cy): same ux_raw, uy_raw without the clamp
        d_ux = d_ux + fx * g_means2d[:, 0]
        d_uy = d_uy + fy * g_means2d[:, 1]
        d_x = r * d_ux
        d_y = r * d_uy
        d_r = d_r + x * d_ux + y * d_uy
        d_z = torch.where(in_depth, g_depths - r * r * d_r, torch.zeros_like(d_r))
        d_p = torch.stack([d_x, d_y, d_z], -1) * in_depth.to(p.dtype)[:, None]
        d_means = torch.bmm(rotations.transpose(1, 2), d_p[:, :, None])[..., 0] if ctx.needs_input_grad[0] else None
        d_W = d_W + d_p[:, :, None] * means[:, None, :]
        return d_means, d_quats, d_scales, d_opacities, d_W, d_p, None, None, None, None, None, None


def projection_reference(means, quats, scales, opacities, rotations, translations, focal, limits, near, far, eps2d, antialiased):
    """The same outputs as :class:`ProjectRows` by plain autograd (the oracle of its backward)."""
    fx, fy, cx, cy = focal
    lx_max, lx_min, ly_max, ly_min = limits
    p = (rotations @ means[:, :, None])[..., 0] + translations
    x, y, z = p.unbind(-1)
    in_depth = (z > near) & (z < far)
    z = torch.where(in_depth, z, torch.ones_like(z))
    tx = z * (x / z).clamp(lx_min, lx_max)
    ty = z * (y / z).clamp(ly_min, ly_max)
    zero = torch.zeros_like(z)
    J = torch.stack([fx / z, zero, -fx * tx / (z * z), zero, fy / z, -fy * ty / (z * z)], -1).reshape(-1, 2, 3)
    A = J @ rotations @ (quat_to_rotmat(quats) * scales[:, None, :])
    cov_xx = (A[:, 0] * A[:, 0]).sum(-1)
    cov_xy = (A[:, 0] * A[:, 1]).sum(-1)
    cov_yy = (A[:, 1] * A[:, 1]).sum(-1)
    det_raw = cov_xx * cov_yy - cov_xy * cov_xy
    cov_xx, cov_yy = cov_xx + eps2d, cov_yy + eps2d
    det = cov_xx * cov_yy - cov_xy * cov_xy
    det = torch.where(in_depth & (det > 0), det, torch.ones_like(det))
    conics = torch.stack([cov_yy / det, -cov_xy / det, cov_xx / det], -1)
    opac = opacities * (det_raw / det).clamp_min(0.0).sqrt() if antialiased else opacities
    return torch.stack([fx * x / z + cx, fy * y / z + cy], -1), conics, z, opac
