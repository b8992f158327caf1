"""Real spherical harmonics up to degree 3 as scalar numba helpers (the 3DGS/Inria basis and signs).

``colour = max(sum_k basis_k(unit dir) sh_k + 0.5, 0)``; the basis of degree ``d`` has ``(d+1)^2``
terms. The helpers write into a caller-owned row of 16 values, so that the per-Gaussian loops
allocate nothing.
"""

from __future__ import annotations

from . import numba_setup  # noqa: F401  (cache folder and threading layer are chosen before numba compiles anything)

from numba import njit

C0 = 0.28209479177387814
C1 = 0.4886025119029199
C20, C21, C22, C23, C24 = 1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396
C30, C31, C32, C33 = -0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154
C34, C35, C36 = -0.4570457994644658, 1.445305721320277, -0.5900435899266435


@njit(cache=True, inline="always")
def fill_basis(x, y, z, degree, out):
    """``out[:(degree+1)^2]`` = the basis at the unit direction ``(x, y, z)``."""
    out[0] = C0
    if degree >= 1:
        out[1] = -C1 * y
        out[2] = C1 * z
        out[3] = -C1 * x
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out[4] = C20 * x * y
        out[5] = C21 * y * z
        out[6] = C22 * (2.0 * zz - xx - yy)
        out[7] = C23 * x * z
        out[8] = C24 * (xx - yy)
        if degree >= 3:
            out[9] = C30 * y * (3.0 * xx - yy)
            out[10] = C31 * x * y * z
            out[11] = C32 * y * (4.0 * zz - xx - yy)
            out[12] = C33 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)
            out[13] = C34 * x * (4.0 * zz - xx - yy)
            out[14] = C35 * z * (xx - yy)
            out[15] = C36 * x * (xx - 3.0 * yy)


@njit(cache=True, inline="always")
def basis_gradient(x, y, z, degree, g):
    """``sum_k g_k d basis_k / d(x, y, z)`` at the unit direction ``(x, y, z)``, ``g``: 16 values."""
    dx = dy = dz = 0.0
    if degree >= 1:
        dx -= C1 * g[3]
        dy -= C1 * g[1]
        dz += C1 * g[2]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        g4, g5, g6, g7, g8 = C20 * g[4], C21 * g[5], C22 * g[6], C23 * g[7], C24 * g[8]
        dx += y * g4 + x * (2.0 * (g8 - g6)) + z * g7
        dy += x * g4 + z * g5 - y * (2.0 * (g6 + g8))
        dz += y * g5 + z * (4.0 * g6) + x * g7
        if degree >= 3:
            xy, yz, xz = x * y, y * z, x * z
            g9, g10, g11, g12 = C30 * g[9], C31 * g[10], C32 * g[11], C33 * g[12]
            g13, g14, g15 = C34 * g[13], C35 * g[14], C36 * g[15]
            dx += (xy * (6.0 * g9 - 2.0 * g11) + yz * g10 - xz * (6.0 * g12 - 2.0 * g14)
                   + (4.0 * zz - 3.0 * xx - yy) * g13 + (3.0 * xx - 3.0 * yy) * g15)
            dy += ((3.0 * xx - 3.0 * yy) * g9 + xz * g10 + (4.0 * zz - xx - 3.0 * yy) * g11
                   - yz * (6.0 * g12 + 2.0 * g14) - xy * (2.0 * g13 + 6.0 * g15))
            dz += (xy * g10 + yz * (8.0 * g11) + (6.0 * zz - 3.0 * xx - 3.0 * yy) * g12
                   + xz * (8.0 * g13) + (xx - yy) * g14)
    return dx, dy, dz
