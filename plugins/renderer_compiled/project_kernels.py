"""Culling and EWA projection of (pose, Gaussian) pairs in numba, forward and hand-written backward.

Per pair (``W, t``: the pose; ``m, q, s, o``: the Gaussian; ``c = -W^T t`` the camera centre)::

    p = W m + t = (x, y, z)           r = 1 / z
    ux = clamp(x r), uy = clamp(y r)  (the x/z, y/z limits: 1.3x the half field of view)
    T0 = fx r (W0 - ux W2)            T1 = fy r (W1 - uy W2)      (T = J W, rows of [2, 3])
    A = T rot(q) diag(s)              cov = A A^T + eps2d I        conic = cov^-1 as (a, b, c)
    u = fx x r + cx, v = fy y r + cy  opacity = o [* sqrt(det(A A^T) / det(cov)) if antialiased]
    colour = max(SH(m - c) + 0.5, 0)  depth = z

the same formulas as ``renderer=torch`` (gsplat's conventions). The kernels read the map in its
own dtype and compute in float64 (each value read goes through ``float``: float32 arithmetic
would otherwise creep in); one pair per loop iteration; the backward is their chain rule, per
pair, with the pose gradient summed per chunk of pairs (one chunk per loop iteration, so the
parallel loop has no shared accumulator).
"""

from __future__ import annotations

import math

from . import numba_setup  # noqa: F401  (cache folder and threading layer are chosen before numba compiles anything)

import numpy as np
from numba import njit, prange

from .sh_kernels import basis_gradient, fill_basis

ALPHA_MIN = 1.0 / 255.0  # fragments below this opacity are skipped, so are Gaussians below it
EXTENT_MAX_SIGMA = math.sqrt(2.0 * math.log(255.0))  # where opacity 1 falls to 1/255 (3.33 sigma)


@njit(cache=True, parallel=True)
def cull_pairs(means, scales, opacities, poses, fx, fy, cx, cy, width, height, near, far, gain_x, gain_y, slack, keep):
    """``keep [B, N]`` (uint8) = 1 for the pairs that may touch the image (a superset of the visible ones).

    ``means, scales [N, 3]``, ``opacities [N]``, ``poses [B, 4, 4]``. A Gaussian of 3D reach ``R``
    (3.33 x its largest scale) at depth ``z`` reaches at most ``gain R / z + slack`` pixels from
    its projected centre; the test multiplies through by ``z > 0`` (no division). One pose at a time,
    its entries held in locals, the tests combined without branches (1.6x faster than branching
    per test, per pose entry read).
    """
    num = means.shape[0]
    half_w, half_h = 0.5 * width, 0.5 * height
    offset_x, offset_y = cx - half_w, cy - half_h
    bound_x, bound_y = half_w + slack, half_h + slack
    for b in range(poses.shape[0]):
        r00, r01, r02, t0 = poses[b, 0, 0], poses[b, 0, 1], poses[b, 0, 2], poses[b, 0, 3]
        r10, r11, r12, t1 = poses[b, 1, 0], poses[b, 1, 1], poses[b, 1, 2], poses[b, 1, 3]
        r20, r21, r22, t2 = poses[b, 2, 0], poses[b, 2, 1], poses[b, 2, 2], poses[b, 2, 3]
        for n in prange(num):
            mx, my, mz = means[n, 0], means[n, 1], means[n, 2]
            reach = EXTENT_MAX_SIGMA * max(scales[n, 0], max(scales[n, 1], scales[n, 2]))
            x = r00 * mx + r01 * my + r02 * mz + t0
            y = r10 * mx + r11 * my + r12 * mz + t1
            z = r20 * mx + r21 * my + r22 * mz + t2
            inside = ((opacities[n] >= ALPHA_MIN) & (z > near) & (z < far)
                      & (abs(fx * x + offset_x * z) < z * bound_x + gain_x * reach)
                      & (abs(fy * y + offset_y * z) < z * bound_y + gain_y * reach))
            keep[b, n] = 1 if inside else 0


@njit(cache=True)
def kept_pairs(keep):
    """``(pair_pose, pair_gauss)`` ``[M]`` (int64, contiguous) of the entries of ``keep [B, N]`` set,
    pose-major: ``np.nonzero``'s result, several times faster on one core."""
    count = 0
    for b in range(keep.shape[0]):
        for n in range(keep.shape[1]):
            count += keep[b, n]
    pair_pose, pair_gauss = np.empty(count, np.int64), np.empty(count, np.int64)
    at = 0
    for b in range(keep.shape[0]):
        for n in range(keep.shape[1]):
            if keep[b, n]:
                pair_pose[at], pair_gauss[at] = b, n
                at += 1
    return pair_pose, pair_gauss


@njit(cache=True, inline="always")
def _rotation(qw, qx, qy, qz):
    """Row-major entries of the rotation of the normalised wxyz quaternion, and the norm."""
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w, x, y, z = qw / norm, qx / norm, qy / norm, qz / norm
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
        norm,
    )


@njit(cache=True, parallel=True)
def project_pairs(
    pair_pose, pair_gauss, means, quats, scales, opacities, sh, degree, poses, centres,
    fx, fy, cx, cy, lx_max, lx_min, ly_max, ly_min, width, height, near, far, eps2d, antialiased, num_chunks,
    means2d, conics, opac2d, depths, colors, extents, visible,
):
    """Project the candidate pairs ``[M]`` (``pair_pose``, ``pair_gauss``).

    Inputs: the map (``means [N, 3]``, ``quats [N, 4]``, ``scales [N, 3]``, ``opacities [N]``,
    ``sh [N, K, 3]`` with ``K >= (degree+1)^2``), ``poses [B, 4, 4]``, ``centres [B, 3]``.
    Outputs per pair: ``means2d [M, 2]``, ``conics [M, 3]``, ``opac2d [M]``, ``depths [M]``,
    ``colors [M, 3]``, ``extents [M, 2]`` (half sizes of the alpha >= 1/255 box), ``visible [M]``
    (in depth, positive determinant, opacity >= 1/255 and the box meets the pixel centres).
    Invisible pairs get no colour. ``num_chunks`` chunks of pairs run in parallel, each with its own
    scratch row of SH basis values.
    """
    num_coef = (degree + 1) * (degree + 1)
    num_pairs = pair_pose.shape[0]
    per_chunk = (num_pairs + num_chunks - 1) // num_chunks
    for chunk in prange(num_chunks):
        basis = np.empty(16)
        for i in range(chunk * per_chunk, min(num_pairs, (chunk + 1) * per_chunk)):
            b, n = pair_pose[i], pair_gauss[i]
            visible[i] = 0
            m0, m1, m2 = float(means[n, 0]), float(means[n, 1]), float(means[n, 2])
            x = poses[b, 0, 0] * m0 + poses[b, 0, 1] * m1 + poses[b, 0, 2] * m2 + poses[b, 0, 3]
            y = poses[b, 1, 0] * m0 + poses[b, 1, 1] * m1 + poses[b, 1, 2] * m2 + poses[b, 1, 3]
            z = poses[b, 2, 0] * m0 + poses[b, 2, 1] * m1 + poses[b, 2, 2] * m2 + poses[b, 2, 3]
            if not (z > near and z < far):
                continue
            r = 1.0 / z
            ux = min(max(x * r, lx_min), lx_max)
            uy = min(max(y * r, ly_min), ly_max)
            fr, gr = fx * r, fy * r
            t00 = fr * (poses[b, 0, 0] - ux * poses[b, 2, 0])
            t01 = fr * (poses[b, 0, 1] - ux * poses[b, 2, 1])
            t02 = fr * (poses[b, 0, 2] - ux * poses[b, 2, 2])
            t10 = gr * (poses[b, 1, 0] - uy * poses[b, 2, 0])
            t11 = gr * (poses[b, 1, 1] - uy * poses[b, 2, 1])
            t12 = gr * (poses[b, 1, 2] - uy * poses[b, 2, 2])
            qw, qx, qy, qz = float(quats[n, 0]), float(quats[n, 1]), float(quats[n, 2]), float(quats[n, 3])
            q00, q01, q02, q10, q11, q12, q20, q21, q22, _ = _rotation(qw, qx, qy, qz)
            s0, s1, s2 = float(scales[n, 0]), float(scales[n, 1]), float(scales[n, 2])
            # A = T rot diag(s)
            a00 = (t00 * q00 + t01 * q10 + t02 * q20) * s0
            a01 = (t00 * q01 + t01 * q11 + t02 * q21) * s1
            a02 = (t00 * q02 + t01 * q12 + t02 * q22) * s2
            a10 = (t10 * q00 + t11 * q10 + t12 * q20) * s0
            a11 = (t10 * q01 + t11 * q11 + t12 * q21) * s1
            a12 = (t10 * q02 + t11 * q12 + t12 * q22) * s2
            raw_xx = a00 * a00 + a01 * a01 + a02 * a02
            raw_xy = a00 * a10 + a01 * a11 + a02 * a12
            raw_yy = a10 * a10 + a11 * a11 + a12 * a12
            cxx, cyy = raw_xx + eps2d, raw_yy + eps2d
            det = cxx * cyy - raw_xy * raw_xy
            if not det > 0.0:
                continue
            inv_det = 1.0 / det
            opac = float(opacities[n])
            if antialiased:
                opac *= math.sqrt(max((raw_xx * raw_yy - raw_xy * raw_xy) * inv_det, 0.0))
            u, v = fx * x * r + cx, fy * y * r + cy
            means2d[i, 0], means2d[i, 1] = u, v
            conics[i, 0], conics[i, 1], conics[i, 2] = cyy * inv_det, -raw_xy * inv_det, cxx * inv_det
            opac2d[i] = opac
            depths[i] = z
            if not opac >= ALPHA_MIN:
                continue
            # alpha >= 1/255 inside d^T cov^-1 d <= 2 log(255 o): its bounding box
            r2 = 2.0 * math.log(max(opac * 255.0, 1.0))
            ex, ey = math.sqrt(r2 * cxx), math.sqrt(r2 * cyy)
            extents[i, 0], extents[i, 1] = ex, ey
            if u + ex < 0.5 or u - ex > width - 0.5 or v + ey < 0.5 or v - ey > height - 0.5:
                continue
            visible[i] = 1
            dx, dy, dz = m0 - centres[b, 0], m1 - centres[b, 1], m2 - centres[b, 2]
            if degree > 0:
                norm = max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
                dx, dy, dz = dx / norm, dy / norm, dz / norm
            fill_basis(dx, dy, dz, degree, basis)
            for ch in range(3):
                raw = 0.0
                for k in range(num_coef):
                    raw += basis[k] * float(sh[n, k, ch])
                colors[i, ch] = max(raw + 0.5, 0.0)


@njit(cache=True, inline="always")
def _quat_backward(qw, qx, qy, qz, norm, g00, g01, g02, g10, g11, g12, g20, g21, g22):
    """Gradient w.r.t. the unnormalised wxyz quaternion of :func:`_rotation` from that of its entries."""
    w, x, y, z = qw / norm, qx / norm, qy / norm, qz / norm
    d_w = 2.0 * (-z * g01 + y * g02 + z * g10 - x * g12 - y * g20 + x * g21)
    d_x = 2.0 * (y * g01 + z * g02 + y * g10 - 2.0 * x * g11 - w * g12 + z * g20 + w * g21 - 2.0 * x * g22)
    d_y = 2.0 * (-2.0 * y * g00 + x * g01 + w * g02 + x * g10 + z * g12 - w * g20 + z * g21 - 2.0 * y * g22)
    d_z = 2.0 * (-2.0 * z * g00 - w * g01 + x * g02 + w * g10 - 2.0 * z * g11 + y * g12 + x * g20 + y * g21)
    radial = w * d_w + x * d_x + y * d_y + z * d_z  # the normalisation removes the radial part
    return (d_w - w * radial) / norm, (d_x - x * radial) / norm, (d_y - y * radial) / norm, (d_z - z * radial) / norm


@njit(cache=True, parallel=True)
def project_pairs_backward(
    pair_pose, pair_gauss, means, quats, scales, opacities, sh, degree, poses, centres,
    fx, fy, lx_max, lx_min, ly_max, ly_min, eps2d, antialiased,
    colors, g_pairs, gaussian_grads, num_chunks, d_means, d_quats, d_scales, d_opacities, d_sh, d_pose_chunks,
):
    """Chain rule of :func:`project_pairs` for visible pairs ``[M]`` (those it marked visible).

    Gradients in: ``g_pairs [M, 10]`` (float64) per pair, columns mean x, y, conic a, b, c,
    opacity, colour r, g, b, depth (``raster_kernels.GRADIENT``); ``colors [M, 3]``: the forward's
    colours (0 where the clamp at 0 held). Out, per pair (summed per
    Gaussian by the caller): ``d_means [M, 3]``, ``d_quats [M, 4]``, ``d_scales [M, 3]``,
    ``d_opacities [M]``, ``d_sh [M, (degree+1)^2, 3]`` (the last four only when ``gaussian_grads``);
    per chunk of pairs and pose ``d_pose_chunks [num_chunks, B, 15]``: d/dW (row-major), d/dt,
    d/dcentre.
    """
    num_pairs = pair_pose.shape[0]
    num_coef = (degree + 1) * (degree + 1)
    per_chunk = (num_pairs + num_chunks - 1) // num_chunks
    for chunk in prange(num_chunks):
        acc = d_pose_chunks[chunk]
        basis, d_basis = np.empty(16), np.empty(16)  # scratch of this chunk (in cache, not one row per pair)
        for i in range(chunk * per_chunk, min(num_pairs, (chunk + 1) * per_chunk)):
            b, n = pair_pose[i], pair_gauss[i]
            w00, w01, w02 = poses[b, 0, 0], poses[b, 0, 1], poses[b, 0, 2]
            w10, w11, w12 = poses[b, 1, 0], poses[b, 1, 1], poses[b, 1, 2]
            w20, w21, w22 = poses[b, 2, 0], poses[b, 2, 1], poses[b, 2, 2]
            m0, m1, m2 = float(means[n, 0]), float(means[n, 1]), float(means[n, 2])
            x = w00 * m0 + w01 * m1 + w02 * m2 + poses[b, 0, 3]
            y = w10 * m0 + w11 * m1 + w12 * m2 + poses[b, 1, 3]
            z = w20 * m0 + w21 * m1 + w22 * m2 + poses[b, 2, 3]
            r = 1.0 / z
            ux_raw, uy_raw = x * r, y * r
            ux = min(max(ux_raw, lx_min), lx_max)
            uy = min(max(uy_raw, ly_min), ly_max)
            fr, gr = fx * r, fy * r
            e00, e01, e02 = w00 - ux * w20, w01 - ux * w21, w02 - ux * w22  # T0 / (fx r)
            e10, e11, e12 = w10 - uy * w20, w11 - uy * w21, w12 - uy * w22  # T1 / (fy r)
            t00, t01, t02, t10, t11, t12 = fr * e00, fr * e01, fr * e02, gr * e10, gr * e11, gr * e12
            qw, qx, qy, qz = float(quats[n, 0]), float(quats[n, 1]), float(quats[n, 2]), float(quats[n, 3])
            q00, q01, q02, q10, q11, q12, q20, q21, q22, qnorm = _rotation(qw, qx, qy, qz)
            s0, s1, s2 = float(scales[n, 0]), float(scales[n, 1]), float(scales[n, 2])
            # Mq = rot diag(s), A = T Mq
            k00, k01, k02 = q00 * s0, q01 * s1, q02 * s2
            k10, k11, k12 = q10 * s0, q11 * s1, q12 * s2
            k20, k21, k22 = q20 * s0, q21 * s1, q22 * s2
            a00 = t00 * k00 + t01 * k10 + t02 * k20
            a01 = t00 * k01 + t01 * k11 + t02 * k21
            a02 = t00 * k02 + t01 * k12 + t02 * k22
            a10 = t10 * k00 + t11 * k10 + t12 * k20
            a11 = t10 * k01 + t11 * k11 + t12 * k21
            a12 = t10 * k02 + t11 * k12 + t12 * k22
            raw_xx = a00 * a00 + a01 * a01 + a02 * a02
            raw_xy = a00 * a10 + a01 * a11 + a02 * a12
            raw_yy = a10 * a10 + a11 * a11 + a12 * a12
            cxx, cyy = raw_xx + eps2d, raw_yy + eps2d
            inv_det = 1.0 / (cxx * cyy - raw_xy * raw_xy)
            ca, cb, cc = cyy * inv_det, -raw_xy * inv_det, cxx * inv_det
            # conic = cov^-1: dL/dcov = -Q G Q, the off-diagonal entry counted twice
            ga, gc = g_pairs[i, 2], g_pairs[i, 4]
            h = 0.5 * g_pairs[i, 3]
            d_xx = -(ca * ca * ga + 2.0 * ca * cb * h + cb * cb * gc)
            d_xy = -2.0 * (ca * cb * ga + (ca * cc + cb * cb) * h + cb * cc * gc)
            d_yy = -(cb * cb * ga + 2.0 * cb * cc * h + cc * cc * gc)
            g_opac = g_pairs[i, 5]
            d_opacity = g_opac
            if antialiased:
                ratio_raw = (raw_xx * raw_yy - raw_xy * raw_xy) * inv_det
                if ratio_raw > 0.0:
                    root = math.sqrt(ratio_raw)
                    d_opacity = g_opac * root
                    d_ratio = g_opac * float(opacities[n]) * 0.5 / root
                    d_xx += d_ratio * ((cyy - eps2d) - ratio_raw * cyy) * inv_det
                    d_yy += d_ratio * ((cxx - eps2d) - ratio_raw * cxx) * inv_det
                    d_xy -= d_ratio * 2.0 * raw_xy * (1.0 - ratio_raw) * inv_det
                else:
                    d_opacity = 0.0
            # d/dA, then d/dT = dA Mq^T
            da00, da01, da02 = 2.0 * d_xx * a00 + d_xy * a10, 2.0 * d_xx * a01 + d_xy * a11, 2.0 * d_xx * a02 + d_xy * a12
            da10, da11, da12 = d_xy * a00 + 2.0 * d_yy * a10, d_xy * a01 + 2.0 * d_yy * a11, d_xy * a02 + 2.0 * d_yy * a12
            dt00 = da00 * k00 + da01 * k01 + da02 * k02
            dt01 = da00 * k10 + da01 * k11 + da02 * k12
            dt02 = da00 * k20 + da01 * k21 + da02 * k22
            dt10 = da10 * k00 + da11 * k01 + da12 * k02
            dt11 = da10 * k10 + da11 * k11 + da12 * k12
            dt12 = da10 * k20 + da11 * k21 + da12 * k22
            if gaussian_grads:
                # dMq[k, j] = sum_i T[i, k] dA[i, j]
                dk00, dk01, dk02 = t00 * da00 + t10 * da10, t00 * da01 + t10 * da11, t00 * da02 + t10 * da12
                dk10, dk11, dk12 = t01 * da00 + t11 * da10, t01 * da01 + t11 * da11, t01 * da02 + t11 * da12
                dk20, dk21, dk22 = t02 * da00 + t12 * da10, t02 * da01 + t12 * da11, t02 * da02 + t12 * da12
                d_scales[i, 0] = dk00 * q00 + dk10 * q10 + dk20 * q20
                d_scales[i, 1] = dk01 * q01 + dk11 * q11 + dk21 * q21
                d_scales[i, 2] = dk02 * q02 + dk12 * q12 + dk22 * q22
                gw, gx, gy, gz = _quat_backward(
                    qw, qx, qy, qz, qnorm, dk00 * s0, dk01 * s1, dk02 * s2, dk10 * s0, dk11 * s1, dk12 * s2,
                    dk20 * s0, dk21 * s1, dk22 * s2,
                )
                d_quats[i, 0], d_quats[i, 1], d_quats[i, 2], d_quats[i, 3] = gw, gx, gy, gz
                d_opacities[i] = d_opacity
            # T0 = fx r (W0 - ux W2), T1 = fy r (W1 - uy W2)
            d_r = fx * (e00 * dt00 + e01 * dt01 + e02 * dt02) + fy * (e10 * dt10 + e11 * dt11 + e12 * dt12)
            d_ux = -fr * (w20 * dt00 + w21 * dt01 + w22 * dt02)
            d_uy = -gr * (w20 * dt10 + w21 * dt11 + w22 * dt12)
            if ux_raw < lx_min or ux_raw > lx_max:  # the clamp passes the gradient inside the limits only
                d_ux = 0.0
            if uy_raw < ly_min or uy_raw > ly_max:
                d_uy = 0.0
            d_ux += fx * g_pairs[i, 0]  # means2d uses the unclamped x r, y r
            d_uy += fy * g_pairs[i, 1]
            d_r += x * d_ux + y * d_uy
            dp0, dp1, dp2 = r * d_ux, r * d_uy, g_pairs[i, 9] - r * r * d_r
            # d/dW: from T and from p = W m + t
            acc[b, 0] += fr * dt00 + dp0 * m0
            acc[b, 1] += fr * dt01 + dp0 * m1
            acc[b, 2] += fr * dt02 + dp0 * m2
            acc[b, 3] += gr * dt10 + dp1 * m0
            acc[b, 4] += gr * dt11 + dp1 * m1
            acc[b, 5] += gr * dt12 + dp1 * m2
            acc[b, 6] += -(fr * ux) * dt00 - (gr * uy) * dt10 + dp2 * m0
            acc[b, 7] += -(fr * ux) * dt01 - (gr * uy) * dt11 + dp2 * m1
            acc[b, 8] += -(fr * ux) * dt02 - (gr * uy) * dt12 + dp2 * m2
            acc[b, 9] += dp0
            acc[b, 10] += dp1
            acc[b, 11] += dp2
            dm0 = w00 * dp0 + w10 * dp1 + w20 * dp2
            dm1 = w01 * dp0 + w11 * dp1 + w21 * dp2
            dm2 = w02 * dp0 + w12 * dp1 + w22 * dp2
            # colour = max(SH(dir) + 0.5, 0), dir = m - centre
            vx, vy, vz = m0 - centres[b, 0], m1 - centres[b, 1], m2 - centres[b, 2]
            norm = 1.0
            if degree > 0:
                norm = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-12)
                vx, vy, vz = vx / norm, vy / norm, vz / norm
            # the clamp at 0 passes no gradient: the forward's colour says where it clamped
            g_r = g_pairs[i, 6] if colors[i, 0] > 0.0 else 0.0
            g_g = g_pairs[i, 7] if colors[i, 1] > 0.0 else 0.0
            g_b = g_pairs[i, 8] if colors[i, 2] > 0.0 else 0.0
            if degree > 0 or gaussian_grads:  # degree 0 without SH gradients: the colour has no pose dependence
                fill_basis(vx, vy, vz, degree, basis)
                for k in range(num_coef):
                    d_basis[k] = float(sh[n, k, 0]) * g_r + float(sh[n, k, 1]) * g_g + float(sh[n, k, 2]) * g_b
                    if gaussian_grads:
                        d_sh[i, k, 0], d_sh[i, k, 1], d_sh[i, k, 2] = basis[k] * g_r, basis[k] * g_g, basis[k] * g_b
            if degree > 0:
                du0, du1, du2 = basis_gradient(vx, vy, vz, degree, d_basis)
                radial = vx * du0 + vy * du1 + vz * du2
                dd0, dd1, dd2 = (du0 - vx * radial) / norm, (du1 - vy * radial) / norm, (du2 - vz * radial) / norm
                dm0 += dd0
                dm1 += dd1
                dm2 += dd2
                acc[b, 12] -= dd0
                acc[b, 13] -= dd1
                acc[b, 14] -= dd2
            d_means[i, 0], d_means[i, 1], d_means[i, 2] = dm0, dm1, dm2


@njit(cache=True)
def compact_visible(visible, pair_pose, pair_gauss, means2d, conics, opac2d, depths, colors, extents):
    """Move the rows of the pairs with ``visible`` set to the front of every array, in order (in place:
    a row only moves forward); returns their number."""
    kept = 0
    for i in range(visible.shape[0]):
        if not visible[i]:
            continue
        pair_pose[kept], pair_gauss[kept] = pair_pose[i], pair_gauss[i]
        opac2d[kept], depths[kept] = opac2d[i], depths[i]
        means2d[kept, 0], means2d[kept, 1] = means2d[i, 0], means2d[i, 1]
        conics[kept, 0], conics[kept, 1], conics[kept, 2] = conics[i, 0], conics[i, 1], conics[i, 2]
        colors[kept, 0], colors[kept, 1], colors[kept, 2] = colors[i, 0], colors[i, 1], colors[i, 2]
        extents[kept, 0], extents[kept, 1] = extents[i, 0], extents[i, 1]
        kept += 1
    return kept


@njit(cache=True)
def scatter_rows(rows, index, out):
    """``out[index[i]] += rows[i]`` for ``rows [M, k]`` into ``out [N, k]`` (in order, no races)."""
    for i in range(rows.shape[0]):
        n = index[i]
        for j in range(rows.shape[1]):
            out[n, j] += rows[i, j]

