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


def sh_basis(dirs: torch.Tensor, degree: int) -> torch.Tensor:
    """Basis values ``[..., (degree+1)^2]`` at unit directions ``dirs`` ``[..., 3]``."""
    x, y, z = dirs.unbind(-1)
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
    return torch.stack(out, dim=-1)


def sh_to_color(sh: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """Colour ``[..., 3]`` = max(SH . basis(dir) + 0.5, 0) of coefficients ``[..., K, 3]``.

    ``dirs`` ``[..., 3]`` need not be normalised (camera centre to mean); the degree follows K.
    """
    degree = {1: 0, 4: 1, 9: 2, 16: 3}[int(sh.shape[-2])]
    if degree > 0:
        dirs = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    basis = sh_basis(dirs, degree)  # [..., K]
    lead = sh.shape[:-2]
    # one batched [1, K] @ [K, 3] product per row: about half the cost of multiply-and-sum, forward and backward
    color = torch.bmm(basis.reshape(-1, 1, basis.shape[-1]), sh.reshape(-1, *sh.shape[-2:])).reshape(*lead, 3)
    return (color + 0.5).clamp_min(0.0)
