"""Real spherical harmonics up to degree 3 (the 3DGS/Inria basis and sign convention)."""

from __future__ import annotations

import torch

C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
C3 = (
    -0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
    -0.4570457994644658, 1.445305721320277, -0.5900435899266435,
)


def _basis_terms(x: torch.Tensor, y: torch.Tensor, z: torch.Tensor, degree: int) -> list[torch.Tensor]:
    """The ``(degree+1)^2`` basis values at the unit direction with components ``x, y, z``."""
    out = [torch.full_like(x, C0)]
    if degree >= 1:
        out += [-C1 * y, C1 * z, -C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [
            C2[0] * x * y,
            C2[1] * y * z,
            C2[2] * (2.0 * zz - xx - yy),
            C2[3] * x * z,
            C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            C3[0] * y * (3.0 * xx - yy),
            C3[1] * x * y * z,
            C3[2] * y * (4.0 * zz - xx - yy),
            C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
            C3[4] * x * (4.0 * zz - xx - yy),
            C3[5] * z * (xx - yy),
            C3[6] * x * (xx - 3.0 * yy),
        ]
    return out


def _basis_gradient(x: torch.Tensor, y: torch.Tensor, z: torch.Tensor, degree: int, g: torch.Tensor) -> torch.Tensor:
    """``[3, M]``: ``sum_k g_k d basis_k / d(x, y, z)`` for the basis of :func:`_basis_terms`, ``g [K, M]``."""
    dx = torch.zeros_like(x)
    dy = torch.zeros_like(x)
    dz = torch.zeros_like(x)
    if degree >= 1:
        dx = dx - C1 * g[3]
        dy = dy - C1 * g[1]
        dz = dz + C1 * g[2]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        g4, g5, g6, g7, g8 = C2[0] * g[4], C2[1] * g[5], C2[2] * g[6], C2[3] * g[7], C2[4] * g[8]
        dx = dx + y * g4 + x * (2.0 * (g8 - g6)) + z * g7
        dy = dy + x * g4 + z * g5 - y * (2.0 * (g6 + g8))
        dz = dz + y * g5 + z * (4.0 * g6) + x * g7
    if degree >= 3:
        xy, yz, xz = x * y, y * z, x * z
        g9, g10, g11, g12, g13, g14, g15 = (C3[i] * g[9 + i] for i in range(7))
        dx = (dx + xy * (6.0 * g9 - 2.0 * g11) + yz * g10 - xz * (6.0 * g12 - 2.0 * g14)
              + (4.0 * zz - 3.0 * xx - yy) * g13 + (3.0 * xx - 3.0 * yy) * g15)
        dy = (dy + (3.0 * xx - 3.0 * yy) * g9 + xz * g10 + (4.0 * zz - xx - 3.0 * yy) * g11
              - yz * (6.0 * g12 + 2.0 * g14) - xy * (2.0 * g13 + 6.0 * g15))
        dz = (dz + xy * g10 + yz * (8.0 * g11) + (6.0 * zz - 3.0 * xx - 3.0 * yy) * g12
              + xz * (8.0 * g13) + (xx - yy) * g14)
    return torch.stack([dx, dy, dz])


def sh_basis(dirs: torch.Tensor, degree: int) -> torch.Tensor:
    """Basis values ``[..., (degree+1)^2]`` at unit directions ``dirs`` ``[..., 3]``."""
    return torch.stack(_basis_terms(*dirs.unbind(-1), degree), dim=-1)


def sh_degree_of(sh: torch.Tensor) -> int:
    """SH degree of coefficients ``[..., K, 3]``."""
    return {1: 0, 4: 1, 9: 2, 16: 3}[int(sh.shape[-2])]


def sh_to_color(sh: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """Colour ``[..., 3]`` = max(SH . basis(dir) + 0.5, 0) of coefficients ``[..., K, 3]``.

    ``dirs`` ``[..., 3]`` need not be normalised (camera centre to mean); the degree follows K.
    Plain autograd: the reference renderer's colour and the oracle of :class:`ShColorRows`.
    """
    degree = sh_degree_of(sh)
    if degree > 0:
        dirs = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    basis = sh_basis(dirs, degree)  # [..., K]
    return ((basis[..., None] * sh).sum(-2) + 0.5).clamp_min(0.0)


class ShColorRows(torch.autograd.Function):
    """:func:`sh_to_color` for many Gaussians, attribute-major, with a hand-written backward.

    ``sh [M, K, 3]``, ``dirs [3, M]`` (camera centre to mean, not normalised) -> colour ``[3, M]``.
    Autograd through the ~50 row ops of the basis cost more than the rest of the projection.
    """

    @staticmethod
    def forward(ctx, sh, dirs):
        degree = sh_degree_of(sh)
        norm = (dirs * dirs).sum(0).sqrt().clamp_min(1e-12)
        unit = dirs / norm if degree > 0 else dirs
        basis = torch.stack(_basis_terms(*unit, degree))  # [K, M]
        # one [1, K] @ [K, 3] product per Gaussian, as a batched product
        raw = torch.bmm(basis.t().contiguous()[:, None, :], sh)[:, 0].t()  # [3, M]
        ctx.save_for_backward(sh, unit, norm, basis, raw)
        ctx.degree = degree
        return (raw + 0.5).clamp_min(0.0)

    @staticmethod
    def backward(ctx, grad):
        sh, unit, norm, basis, raw = ctx.saved_tensors
        g_raw = torch.where(raw > -0.5, grad, torch.zeros_like(grad))  # [3, M]; the clamp at 0 passes no gradient
        g_rows = g_raw.t().contiguous()  # [M, 3]
        d_sh = basis.t()[:, :, None] * g_rows[:, None, :] if ctx.needs_input_grad[0] else None
        d_dirs = None
        if ctx.needs_input_grad[1] and ctx.degree > 0:
            d_basis = torch.bmm(sh, g_rows[:, :, None])[..., 0].t()  # [K, M]
            d_unit = _basis_gradient(*unit, ctx.degree, d_basis)
            d_dirs = (d_unit - unit * (unit * d_unit).sum(0)) / norm
        elif ctx.needs_input_grad[1]:
            d_dirs = torch.zeros_like(unit)
        return d_sh, d_dirs
