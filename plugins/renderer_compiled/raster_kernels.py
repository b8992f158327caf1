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

from . import numba_cache  # noqa: F401  (the cache folder is chosen before numba compiles anything)

import numpy as np
from numba import njit, prange

ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
TRANSMITTANCE_MIN = 1e-4
LIMIT_SLACK = 1e-6  # the cheap sigma test before exp must never skip a fragment the exact test keeps
RECORD = 11  # per listed pair: mean x, mean y, conic a, b, c, opacity, sigma limit, colour r, g, b, depth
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


@njit(cache=True, inline="always")
def _gather_records(start, end, listed_pair, means2d, conics, opac2d, colors, depths):
    """``[L, RECORD]`` contiguous copy of the tile's pairs, in list order."""
    rec = np.empty((end - start, RECORD))
    for k in range(end - start):
        i = listed_pair[start + k]
        rec[k, 0], rec[k, 1] = means2d[i, 0], means2d[i, 1]
        rec[k, 2], rec[k, 3], rec[k, 4] = conics[i, 0], conics[i, 1], conics[i, 2]
        rec[k, 5] = opac2d[i]
        rec[k, 6] = math.log(255.0 * opac2d[i]) + LIMIT_SLACK  # sigma above it: alpha < 1/255
        rec[k, 7], rec[k, 8], rec[k, 9] = colors[i, 0], colors[i, 1], colors[i, 2]
        rec[k, 10] = depths[i]
    return rec


@njit(cache=True, parallel=True)
def composite_forward(tile_start, listed_pair, means2d, conics, opac2d, colors, depths, tile_size, tiles_x, tiles_y,
                      width, height, out, walked):
    """``out [B, H, W, 5]`` (float64, zeroed): accumulated colour, depth and alpha; ``walked [B, H, W]``
    (int32): the fragments each pixel walked before its early stop (all when none)."""
    per_image = tiles_x * tiles_y
    for t in prange(tile_start.shape[0] - 1):
        start, end = tile_start[t], tile_start[t + 1]
        if end == start:
            continue
        b, local = t // per_image, t % per_image
        px0, py0 = (local % tiles_x) * tile_size, (local // tiles_x) * tile_size
        rec = _gather_records(start, end, listed_pair, means2d, conics, opac2d, colors, depths)
        count = end - start
        for py in range(py0, min(py0 + tile_size, height)):
            for px in range(px0, min(px0 + tile_size, width)):
                cx, cy = px + 0.5, py + 0.5
                trans = 1.0
                acc_r = acc_g = acc_b = acc_d = 0.0
                stop = count
                for k in range(count):
                    dx, dy = cx - rec[k, 0], cy - rec[k, 1]
                    sigma = 0.5 * (rec[k, 2] * dx * dx + rec[k, 4] * dy * dy) + rec[k, 3] * dx * dy
                    if sigma > rec[k, 6]:
                        continue
                    alpha = min(ALPHA_MAX, rec[k, 5] * math.exp(-sigma))
                    if alpha < ALPHA_MIN:
                        continue
                    next_trans = trans * (1.0 - alpha)
                    if next_trans <= TRANSMITTANCE_MIN:
                        stop = k
                        break
                    w = alpha * trans
                    acc_r += w * rec[k, 7]
                    acc_g += w * rec[k, 8]
                    acc_b += w * rec[k, 9]
                    acc_d += w * rec[k, 10]
                    trans = next_trans
                pixel = out[b, py, px]
                pixel[0], pixel[1], pixel[2], pixel[3], pixel[4] = acc_r, acc_g, acc_b, acc_d, 1.0 - trans
                walked[b, py, px] = stop


@njit(cache=True, parallel=True)
def composite_backward(tile_start, listed_pair, means2d, conics, opac2d, colors, depths, tile_size, tiles_x, tiles_y,
                       width, height, out, walked, grad_out, grad_listed):
    """``grad_listed [R, GRADIENT]`` (zeroed): the gradient of each listed (tile, pair) entry from
    ``grad_out [B, H, W, 5]``, the gradient of :func:`composite_forward`'s ``out``."""
    per_image = tiles_x * tiles_y
    for t in prange(tile_start.shape[0] - 1):
        start, end = tile_start[t], tile_start[t + 1]
        if end == start:
            continue
        b, local = t // per_image, t % per_image
        px0, py0 = (local % tiles_x) * tile_size, (local // tiles_x) * tile_size
        rec = _gather_records(start, end, listed_pair, means2d, conics, opac2d, colors, depths)
        grad = grad_listed[start:end]
        for py in range(py0, min(py0 + tile_size, height)):
            for px in range(px0, min(px0 + tile_size, width)):
                g = grad_out[b, py, px]
                o = out[b, py, px]
                cx, cy = px + 0.5, py + 0.5
                g_r, g_g, g_b, g_d, g_a = g[0], g[1], g[2], g[3], g[4]
                total = o[0] * g_r + o[1] * g_g + o[2] * g_b + o[3] * g_d + o[4] * g_a
                trans = 1.0
                prefix = 0.0
                for k in range(walked[b, py, px]):
                    dx, dy = cx - rec[k, 0], cy - rec[k, 1]
                    sigma = 0.5 * (rec[k, 2] * dx * dx + rec[k, 4] * dy * dy) + rec[k, 3] * dx * dy
                    if sigma > rec[k, 6]:
                        continue
                    falloff = math.exp(-sigma)
                    raw = rec[k, 5] * falloff
                    alpha = min(ALPHA_MAX, raw)
                    if alpha < ALPHA_MIN:
                        continue
                    w = alpha * trans
                    f_dot_g = rec[k, 7] * g_r + rec[k, 8] * g_g + rec[k, 9] * g_b + rec[k, 10] * g_d + g_a
                    prefix += w * f_dot_g
                    d_alpha = trans * f_dot_g - (total - prefix) / (1.0 - alpha)
                    row = grad[k]
                    row[6] += w * g_r
                    row[7] += w * g_g
                    row[8] += w * g_b
                    row[9] += w * g_d
                    if raw < ALPHA_MAX:  # at the 0.99 clamp alpha does not depend on the Gaussian
                        row[5] += d_alpha * falloff
                        d_sigma = -d_alpha * alpha
                        a, bb, c = rec[k, 2], rec[k, 3], rec[k, 4]
                        # d = pixel - mean: d sigma / d mean = -(conic d)
                        row[0] -= d_sigma * (a * dx + bb * dy)
                        row[1] -= d_sigma * (bb * dx + c * dy)
                        row[2] += d_sigma * 0.5 * dx * dx
                        row[3] += d_sigma * dx * dy
                        row[4] += d_sigma * 0.5 * dy * dy
                    trans *= 1.0 - alpha

