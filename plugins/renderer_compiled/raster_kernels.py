"""Tile binning and per-pixel front-to-back compositing in numba, forward and hand-written backward.

Binning: every visible pair is listed once per tile whose pixel centres its alpha >= 1/255
ellipse reaches; the pairs are visited in depth order and a stable counting sort by tile keeps each
tile's list front to back. Compositing runs one tile per iteration of a parallel loop and, per
pixel (centre ``(x + 0.5, y + 0.5)``), walks the tile's list as the 3DGS rasterizer does::

    alpha_k = min(0.99, o_k exp(-sigma_k))     skipped below 1/255
    T_{k+1} = T_k (1 - alpha_k)                the fragment that would take T to <= 1e-4 ends the pixel
    out = sum_k alpha_k T_k (colour_k, depth_k, 1)

and records how many fragments it walked. The backward pass walks them again with

    dL/dalpha_k = T_k (f_k . g) - (sum_{j > k} w_j (f_j . g)) / (1 - alpha_k),

the suffix sum being ``out . g`` minus the running prefix (``out`` kept in float64 for that), and
writes the gradient of each (tile, pair) entry into its own row, so no two threads write the same
memory; the rows are summed per pair afterwards.
"""

from __future__ import annotations

import math

from . import numba_setup  # noqa: F401  (cache folder and threading layer are chosen before numba compiles anything)

import numpy as np
from numba import njit, prange

ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
TRANSMITTANCE_MIN = 1e-4
SIGMA_CAP = 6.0  # above log(255) (the largest sigma with alpha >= 1/255): the range of _exp_neg
LIMIT_SLACK = 1e-6  # the ellipse a fragment visits is widened by it: never skips a pixel the exact alpha test keeps
GRADIENT = 10  # per listed pair: mean x, mean y, conic a, b, c, opacity, colour r, g, b, depth


@njit(cache=True, inline="always")
def _tile_rect(mx, my, ex, ey, tile_size, width, height):
    """Inclusive tile range (tx0, tx1, ty0, ty1) of the pixel centres within the box ``mean +- extent``."""
    x0 = min(max(math.floor(mx - ex - 0.5), 0), width - 1)
    x1 = min(max(math.ceil(mx + ex - 0.5), 0), width - 1)
    y0 = min(max(math.floor(my - ey - 0.5), 0), height - 1)
    y1 = min(max(math.ceil(my + ey - 0.5), 0), height - 1)
    return int(x0) // tile_size, int(x1) // tile_size, int(y0) // tile_size, int(y1) // tile_size


@njit(cache=True, inline="always")
def _nearest_to_zero(lo, length):
    """The point of ``[lo, lo + length]`` nearest to 0."""
    return lo - min(max(lo, -length), 0.0)


@njit(cache=True, inline="always")
def _touches(mx, my, a, b, c, limit, x0, y0, tile_size):
    """Does ``sigma = (a dx^2 + c dy^2) / 2 + b dx dy <= limit`` hold at a pixel centre of the tile at
    pixel ``(x0, y0)``? The convex sigma's minimum over the rectangle of centres lies on a segment
    facing the mean: one vertical and one horizontal segment, each by its closed-form minimum.
    Conservative by a small slack (float rounding)."""
    span = tile_size - 1.0
    lo_x, lo_y = x0 + 0.5 - mx, y0 + 0.5 - my
    dx = _nearest_to_zero(lo_x, span)
    dy = min(max(-b / c * dx, lo_y), lo_y + span)
    best = 0.5 * a * dx * dx + b * dx * dy + 0.5 * c * dy * dy
    dy = _nearest_to_zero(lo_y, span)
    dx = min(max(-b / a * dy, lo_x), lo_x + span)
    best = min(best, 0.5 * a * dx * dx + b * dx * dy + 0.5 * c * dy * dy)
    return best <= limit * (1.0 + 1e-5) + 1e-5


@njit(cache=True, parallel=True)
def count_tiles(order, means2d, conics, opac2d, extents, tile_size, width, height, counts):
    """``counts[j]``: tiles reached by pair ``order[j]``."""
    for j in prange(order.shape[0]):
        i = order[j]
        mx, my, a, b, c = means2d[i, 0], means2d[i, 1], conics[i, 0], conics[i, 1], conics[i, 2]
        limit = math.log(255.0 * opac2d[i])
        tx0, tx1, ty0, ty1 = _tile_rect(mx, my, extents[i, 0], extents[i, 1], tile_size, width, height)
        count = 0
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                if _touches(mx, my, a, b, c, limit, tx * tile_size, ty * tile_size, tile_size):
                    count += 1
        counts[j] = count


@njit(cache=True, parallel=True)
def list_tiles(order, pair_pose, means2d, conics, opac2d, extents, tile_size, tiles_x, tiles_y, width, height, offsets,
               tile_of, pair_of):
    """Entries ``offsets[j] ..`` of ``tile_of`` / ``pair_of`` [R]: the tiles of pair ``order[j]`` (as :func:`count_tiles`)."""
    per_image = tiles_x * tiles_y
    for j in prange(order.shape[0]):
        i = order[j]
        mx, my, a, b, c = means2d[i, 0], means2d[i, 1], conics[i, 0], conics[i, 1], conics[i, 2]
        limit = math.log(255.0 * opac2d[i])
        tx0, tx1, ty0, ty1 = _tile_rect(mx, my, extents[i, 0], extents[i, 1], tile_size, width, height)
        out = offsets[j]
        base = pair_pose[i] * per_image
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                if _touches(mx, my, a, b, c, limit, tx * tile_size, ty * tile_size, tile_size):
                    tile_of[out] = base + ty * tiles_x + tx
                    pair_of[out] = i
                    out += 1


@njit(cache=True)
def sort_by_tile(tile_of, pair_of, num_tiles, tile_start, listed_pair):
    """Stable counting sort of the entries by tile: ``listed_pair [R]``, tile ``t`` at
    ``tile_start[t] .. tile_start[t + 1]`` (``tile_start [num_tiles + 1]``)."""
    tile_start[:] = 0
    for r in range(tile_of.shape[0]):
        tile_start[tile_of[r] + 1] += 1
    for t in range(num_tiles):
        tile_start[t + 1] += tile_start[t]
    cursor = tile_start[:num_tiles].copy()
    for r in range(tile_of.shape[0]):
        t = tile_of[r]
        listed_pair[cursor[t]] = pair_of[r]
        cursor[t] += 1


@njit(cache=True, inline="always", fastmath={"contract"})
def _exp_neg(sigma):
    """``exp(-sigma)`` for ``0 <= sigma <= SIGMA_CAP`` to float64 precision (relative error < 1e-15):
    ``exp(-sigma / 8)^8``, the inner factor by its Taylor series about ``sigma / 8 = 3/8`` (14 terms).
    No library call, so the loops over a tile row vectorize (a call to ``exp`` would not)."""
    x = sigma * 0.125 - 0.375
    p = -1.1037208656681735e-10
    p = p * x + 1.4348371253686255e-09
    p = p * x - 1.7218045504423506e-08
    p = p * x + 1.8939850054865858e-07
    p = p * x - 1.8939850054865858e-06
    p = p * x + 1.7045865049379273e-05
    p = p * x - 0.00013636692039503418
    p = p * x + 0.0009545684427652392
    p = p * x - 0.005727410656591435
    p = p * x + 0.028637053282957178
    p = p * x - 0.11454821313182871
    p = p * x + 0.3436446393954861
    p = p * x - 0.6872892787909722
    p = p * x + 0.6872892787909722
    p = p * p
    p = p * p
    return p * p


@njit(cache=True, inline="always")
def _ellipse_rows(my, a, b, c, limit, row_lo, row_hi):
    """Rows ``row0 .. row1`` (within ``[row_lo, row_hi]``) whose pixel centres may meet the ellipse
    ``sigma <= limit``, which spans ``|dy| <= sqrt(2 a limit / (a c - b^2))``."""
    half = math.sqrt(max(2.0 * a * limit / (a * c - b * b), 0.0))
    row0 = max(row_lo, int(math.ceil(max(my - half - 0.5, row_lo - 1.0))))
    row1 = min(row_hi, int(math.floor(min(my + half - 0.5, row_hi + 1.0))))
    return row0, row1


@njit(cache=True, inline="always")
def _tile_of(t, tiles_x, tiles_y, tile_size, width, height):
    """(image, first column, first row, last column, last row) of global tile ``t``."""
    per_image = tiles_x * tiles_y
    b, local = t // per_image, t % per_image
    px0, py0 = (local % tiles_x) * tile_size, (local // tiles_x) * tile_size
    return b, px0, py0, min(px0 + tile_size, width) - 1, min(py0 + tile_size, height) - 1


@njit(cache=True, parallel=True, fastmath={"contract"})
def composite_forward(tile_start, listed_pair, means2d, conics, opac2d, colors, depths, tile_size, tiles_x, tiles_y,
                      width, height, out, walked):
    """``out [B, H, W, 5]`` (float64, zeroed): accumulated colour, depth and alpha; ``walked [B, H, W]``
    (int32, zeroed): the list position at which each pixel stopped early (the list length when it did not).

    Fragment-major within a tile: each listed pair updates the whole tile rows that its
    ``alpha >= 1/255`` ellipse spans, branch-free (selects instead of ``if``) so that the row loop
    runs on SIMD lanes; the per-pixel state (transmittance, sums, stop) lives in the tile's arrays,
    and the per-pixel decisions are those of a per-pixel walk of the list.
    """
    pixels = tile_size * tile_size
    for t in prange(tile_start.shape[0] - 1):
        start, end = tile_start[t], tile_start[t + 1]
        if end == start:
            continue
        count = end - start
        b, px0, py0, px1, py1 = _tile_of(t, tiles_x, tiles_y, tile_size, width, height)
        trans = np.ones(pixels)
        acc_r, acc_g, acc_b, acc_d = np.zeros(pixels), np.zeros(pixels), np.zeros(pixels), np.zeros(pixels)
        stop = np.full(pixels, -1, np.int64)  # -1: outside the image, never composited
        for py in range(py0, py1 + 1):
            for px in range(px0, px1 + 1):
                stop[(py - py0) * tile_size + (px - px0)] = count  # count: not stopped
        remaining = (px1 - px0 + 1) * (py1 - py0 + 1)
        for k in range(count):
            i = listed_pair[start + k]
            mx, my, a, bb, c, o = means2d[i, 0], means2d[i, 1], conics[i, 0], conics[i, 1], conics[i, 2], opac2d[i]
            col_r, col_g, col_b, depth = colors[i, 0], colors[i, 1], colors[i, 2], depths[i]
            limit = math.log(255.0 * o) + LIMIT_SLACK  # sigma above it: alpha < 1/255
            row0, row1 = _ellipse_rows(my, a, bb, c, limit, py0, py1)
            ha, hc = 0.5 * a, 0.5 * c
            for py in range(row0, row1 + 1):
                dy = py + 0.5 - my
                row_const, row_lin = hc * dy * dy, bb * dy
                # row views: indices from the range below are known non-negative, so the loop vectorizes
                lo, hi = (py - py0) * tile_size, (py - py0 + 1) * tile_size
                r_trans, r_stop = trans[lo:hi], stop[lo:hi]
                r_acc_r, r_acc_g, r_acc_b, r_acc_d = acc_r[lo:hi], acc_g[lo:hi], acc_b[lo:hi], acc_d[lo:hi]
                x_first = px0 + 0.5 - mx
                stopped = 0
                for j in range(tile_size):
                    dx = x_first + j
                    sigma = dx * (ha * dx + row_lin) + row_const
                    alpha = min(ALPHA_MAX, o * _exp_neg(min(max(sigma, 0.0), SIGMA_CAP)))
                    live = (r_stop[j] == count) & (sigma <= limit) & (alpha >= ALPHA_MIN)
                    tr = r_trans[j]
                    next_trans = tr * (1.0 - alpha)
                    ends = live & (next_trans <= TRANSMITTANCE_MIN)
                    use = live & (next_trans > TRANSMITTANCE_MIN)
                    w = alpha * tr if use else 0.0
                    r_acc_r[j] += w * col_r
                    r_acc_g[j] += w * col_g
                    r_acc_b[j] += w * col_b
                    r_acc_d[j] += w * depth
                    r_trans[j] = next_trans if use else tr
                    r_stop[j] = k if ends else r_stop[j]
                    stopped += ends
                remaining -= stopped
            if remaining == 0:
                break
        for py in range(py0, py1 + 1):
            for px in range(px0, px1 + 1):
                p = (py - py0) * tile_size + (px - px0)
                pixel = out[b, py, px]
                pixel[0], pixel[1], pixel[2], pixel[3], pixel[4] = acc_r[p], acc_g[p], acc_b[p], acc_d[p], 1.0 - trans[p]
                walked[b, py, px] = stop[p]


@njit(cache=True, parallel=True, fastmath={"reassoc", "contract"})
def composite_backward(tile_start, listed_pair, means2d, conics, opac2d, colors, depths, tile_size, tiles_x, tiles_y,
                       width, height, out, walked, grad_out, grad_listed):
    """``grad_listed [R, GRADIENT]``: the gradient of each listed (tile, pair) entry from
    ``grad_out [B, H, W, 5]``, the gradient of :func:`composite_forward`'s ``out``; the same
    branch-free fragment-major walk, each pair's gradient summed over the tile's pixels in registers
    (``reassoc``: those sums may be vectorized)."""
    pixels = tile_size * tile_size
    for t in prange(tile_start.shape[0] - 1):
        start, end = tile_start[t], tile_start[t + 1]
        if end == start:
            continue
        b, px0, py0, px1, py1 = _tile_of(t, tiles_x, tiles_y, tile_size, width, height)
        trans = np.ones(pixels)
        prefix = np.zeros(pixels)
        total = np.zeros(pixels)
        gr, gg, gb, gd, ga = np.zeros(pixels), np.zeros(pixels), np.zeros(pixels), np.zeros(pixels), np.zeros(pixels)
        stop = np.zeros(pixels, np.int64)  # 0 outside the image: no fragment is composited there
        last = 0
        for py in range(py0, py1 + 1):
            for px in range(px0, px1 + 1):
                p = (py - py0) * tile_size + (px - px0)
                g, o = grad_out[b, py, px], out[b, py, px]
                gr[p], gg[p], gb[p], gd[p], ga[p] = g[0], g[1], g[2], g[3], g[4]
                total[p] = o[0] * g[0] + o[1] * g[1] + o[2] * g[2] + o[3] * g[3] + o[4] * g[4]
                stop[p] = walked[b, py, px]
                last = max(last, stop[p])
        for k in range(last):
            i = listed_pair[start + k]
            mx, my, a, bb, c, o = means2d[i, 0], means2d[i, 1], conics[i, 0], conics[i, 1], conics[i, 2], opac2d[i]
            col_r, col_g, col_b, depth = colors[i, 0], colors[i, 1], colors[i, 2], depths[i]
            limit = math.log(255.0 * o) + LIMIT_SLACK
            row0, row1 = _ellipse_rows(my, a, bb, c, limit, py0, py1)
            ha, hc = 0.5 * a, 0.5 * c
            g_mx = g_my = g_a = g_b = g_c = g_o = g_r = g_g = g_bl = g_d = 0.0
            for py in range(row0, row1 + 1):
                dy = py + 0.5 - my
                row_const, row_lin = hc * dy * dy, bb * dy
                lo, hi = (py - py0) * tile_size, (py - py0 + 1) * tile_size  # row views, as in the forward
                r_trans, r_stop, r_prefix, r_total = trans[lo:hi], stop[lo:hi], prefix[lo:hi], total[lo:hi]
                r_gr, r_gg, r_gb, r_gd, r_ga = gr[lo:hi], gg[lo:hi], gb[lo:hi], gd[lo:hi], ga[lo:hi]
                x_first = px0 + 0.5 - mx
                for j in range(tile_size):
                    dx = x_first + j
                    sigma = dx * (ha * dx + row_lin) + row_const
                    falloff = _exp_neg(min(max(sigma, 0.0), SIGMA_CAP))
                    raw = o * falloff
                    alpha = min(ALPHA_MAX, raw)
                    live = (k < r_stop[j]) & (sigma <= limit) & (alpha >= ALPHA_MIN)
                    tr = r_trans[j]
                    w = alpha * tr if live else 0.0
                    f_dot_g = col_r * r_gr[j] + col_g * r_gg[j] + col_b * r_gb[j] + depth * r_gd[j] + r_ga[j]
                    pre = r_prefix[j] + w * f_dot_g
                    r_prefix[j] = pre
                    # dL/dalpha; 0 at the 0.99 clamp, where alpha does not depend on the Gaussian
                    d_alpha = tr * f_dot_g - (r_total[j] - pre) / (1.0 - alpha) if live & (raw < ALPHA_MAX) else 0.0
                    g_r += w * r_gr[j]
                    g_g += w * r_gg[j]
                    g_bl += w * r_gb[j]
                    g_d += w * r_gd[j]
                    g_o += d_alpha * falloff
                    d_sigma = -d_alpha * alpha
                    # d = pixel - mean: d sigma / d mean = -(conic d)
                    g_mx -= d_sigma * (a * dx + bb * dy)
                    g_my -= d_sigma * (bb * dx + c * dy)
                    g_a += d_sigma * 0.5 * dx * dx
                    g_b += d_sigma * dx * dy
                    g_c += d_sigma * 0.5 * dy * dy
                    r_trans[j] = tr * (1.0 - alpha) if live else tr
            row = grad_listed[start + k]
            row[0], row[1], row[2], row[3], row[4] = g_mx, g_my, g_a, g_b, g_c
            row[5], row[6], row[7], row[8], row[9] = g_o, g_r, g_g, g_bl, g_d
