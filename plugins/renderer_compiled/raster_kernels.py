"""Tile binning and per-pixel front-to-back compositing in numba, forward and hand-written backward.

Binning: every visible pair is listed once per tile whose pixel centres its alpha >= 1/255
ellipse reaches, in one pass: each pair gets as many slots as its bounding box has tiles, the
slots in depth order, and a stable counting sort of the used slots by tile keeps each tile's list
front to back. Compositing runs one tile per iteration of a parallel loop and, per
pixel (centre ``(x + 0.5, y + 0.5)``), walks the tile's list as the 3DGS rasterizer does::

    alpha_k = min(0.99, o_k exp(-sigma_k))     skipped below 1/255
    T_{k+1} = T_k (1 - alpha_k)                the fragment that would take T to <= 1e-4 ends the pixel
    out = sum_k alpha_k T_k (colour_k, depth_k, 1)

and records how many fragments it walked. The backward pass walks them again with

    dL/dalpha_k = T_k (f_k . g) - (sum_{j > k} w_j (f_j . g)) / (1 - alpha_k),

the suffix sum being ``out . g`` minus the running prefix, and writes the gradient of each
(tile, pair) entry into its own row, so no two threads write the same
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
ALPHA_DEPTH_MIN = 1e-6  # the expected depth is 0 where alpha is at most this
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


@njit(cache=True)
def depth_order(depths):
    """``[M]`` int64: the stable ascending order of ``depths [M]`` (float64), the order of
    ``np.argsort(depths, kind="stable")``: a least-significant-byte-first radix sort of the float
    bits made order-preserving as unsigned integers (sign bit flipped; all bits of negatives), eight
    passes of one byte, a pass skipped where every key has the same byte there (NaN: not ordered
    as numpy does; depths have none)."""
    num = depths.shape[0]
    bits = depths.view(np.uint64)
    keys, index = np.empty(num, np.uint64), np.arange(num)
    sign = np.uint64(1) << np.uint64(63)
    for i in range(num):
        b = np.uint64(0) if bits[i] == sign else bits[i]  # -0.0 sorts as 0.0, as in numpy
        keys[i] = ~b if b & sign else b | sign
    keys_out, index_out = np.empty(num, np.uint64), np.empty(num, np.int64)
    counts = np.empty(257, np.int64)
    for shift in range(0, 64, 8):
        counts[:] = 0
        byte_shift, mask = np.uint64(shift), np.uint64(255)
        for i in range(num):
            counts[((keys[i] >> byte_shift) & mask) + 1] += 1
        if counts.max() == num:
            continue
        for b in range(256):
            counts[b + 1] += counts[b]
        for i in range(num):
            b = (keys[i] >> byte_shift) & mask
            at = counts[b]
            keys_out[at], index_out[at] = keys[i], index[i]
            counts[b] = at + 1
        keys, keys_out = keys_out, keys
        index, index_out = index_out, index
    return index


@njit(cache=True)
def slot_offsets(order, slots, slot_start):
    """``slot_start[order[j]]`` = the slots of the pairs before ``order[j]`` in that order; returns the total."""
    total = 0
    for j in range(order.shape[0]):
        i = order[j]
        slot_start[i] = total
        total += slots[i]
    return total


@njit(cache=True, parallel=True)
def tile_slots(means2d, extents, tile_size, width, height, slots):
    """``slots [M]``: the number of tiles in each pair's box ``mean +- extent`` (at least the tiles it reaches)."""
    for i in prange(means2d.shape[0]):
        tx0, tx1, ty0, ty1 = _tile_rect(means2d[i, 0], means2d[i, 1], extents[i, 0], extents[i, 1], tile_size, width,
                                        height)
        slots[i] = (tx1 - tx0 + 1) * (ty1 - ty0 + 1)


@njit(cache=True, parallel=True)
def list_tiles(pair_pose, means2d, conics, opac2d, extents, tile_size, tiles_x, tiles_y, width, height, needed_tiles,
               slot_start, tile_of, pair_of):
    """Slots ``slot_start[i] ..`` (as many as :func:`tile_slots` gave) of ``tile_of`` / ``pair_of [S]``: the
    needed tiles (``needed_tiles [B tiles]`` non-zero) that pair ``i`` reaches (its ellipse meets a pixel
    centre, :func:`_touches`), then -1 in ``tile_of`` for the slots of its box that it does not reach or
    that are not needed. One pass over the pairs, in their order (the slots may be in another: the caller
    orders them by depth)."""
    per_image = tiles_x * tiles_y
    for i in prange(means2d.shape[0]):
        mx, my, a, b, c = means2d[i, 0], means2d[i, 1], conics[i, 0], conics[i, 1], conics[i, 2]
        limit = math.log(255.0 * opac2d[i])
        tx0, tx1, ty0, ty1 = _tile_rect(mx, my, extents[i, 0], extents[i, 1], tile_size, width, height)
        out = slot_start[i]
        end = out + (tx1 - tx0 + 1) * (ty1 - ty0 + 1)
        base = pair_pose[i] * per_image
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                tile = base + ty * tiles_x + tx
                if needed_tiles[tile] and _touches(mx, my, a, b, c, limit, tx * tile_size, ty * tile_size, tile_size):
                    tile_of[out] = tile
                    pair_of[out] = i
                    out += 1
        for r in range(out, end):
            tile_of[r] = -1


@njit(cache=True)
def sort_by_tile(tile_of, pair_of, num_tiles, tile_start, listed_pair):
    """Stable counting sort of the used slots (``tile_of >= 0``) by tile: ``listed_pair [R]`` (``R`` <=
    the slots), tile ``t`` at ``tile_start[t] .. tile_start[t + 1]`` (``tile_start [num_tiles + 1]``)."""
    tile_start[:] = 0
    for r in range(tile_of.shape[0]):
        if tile_of[r] >= 0:
            tile_start[tile_of[r] + 1] += 1
    for t in range(num_tiles):
        tile_start[t + 1] += tile_start[t]
    cursor = tile_start[:num_tiles].copy()
    for r in range(tile_of.shape[0]):
        t = tile_of[r]
        if t >= 0:
            listed_pair[cursor[t]] = pair_of[r]
            cursor[t] += 1


FRAGMENT = 12  # per listed entry: mean x, y, conic a, b, c, opacity, colour r, g, b, depth, row reach, (padding)


@njit(cache=True, parallel=True)
def pair_records(means2d, conics, opac2d, colors, depths, records):
    """``records [M, FRAGMENT]`` (the compositing dtype): each pair's screen-space values in one row, in
    the layout of a fragment, so that :func:`pack_fragments` gathers one record (one or two cache
    lines) per listed entry, not one line from each of six arrays. The row reach, half the height
    ``sqrt(2 a limit / (a c - b^2))`` of the ellipse ``sigma <= limit`` (``limit = log(255 o)`` widened
    by ``LIMIT_SLACK``: alpha >= 1/255 inside), is rounded up by ``1e-5`` relative: visiting a row
    more is harmless (the alpha test decides), one less is not."""
    for i in prange(means2d.shape[0]):
        a, b, c = conics[i, 0], conics[i, 1], conics[i, 2]
        limit = math.log(255.0 * opac2d[i]) + LIMIT_SLACK
        reach = math.sqrt(max(2.0 * a * limit / (a * c - b * b), 0.0))
        records[i, 0], records[i, 1] = means2d[i, 0], means2d[i, 1]
        records[i, 2], records[i, 3], records[i, 4] = a, b, c
        records[i, 5], records[i, 6], records[i, 7] = opac2d[i], colors[i, 0], colors[i, 1]
        records[i, 8], records[i, 9] = colors[i, 2], depths[i]
        records[i, 10], records[i, 11] = reach * (1.0 + 1e-5), 0.0


@njit(cache=True, parallel=True)
def pack_fragments(listed_pair, records, fragments):
    """``fragments [R, FRAGMENT]``: the record (:func:`pair_records`) of each listed entry's pair, in
    list order, so that the compositing loops read them sequentially."""
    for r in prange(listed_pair.shape[0]):
        i = listed_pair[r]
        for col in range(FRAGMENT):
            fragments[r, col] = records[i, col]


@njit(cache=True, inline="always", fastmath={"contract"})
def _exp_neg(sigma, real):
    """``exp(-sigma)`` for ``0 <= sigma <= SIGMA_CAP`` in the precision of ``real`` (relative error:
    float64 < 1e-15; float32 < 2e-6, the three squarings multiplying the rounding by 8):
    ``exp(-sigma / 8)^8``, the inner factor a polynomial in ``x = sigma / 8 - 3/8``: in float64 its
    Taylor series (14 terms), in float32 a degree-6 fit (7 terms; the relative-weighted least-squares
    Chebyshev fit of ``exp(-(x + 3/8))`` on ``|x| <= 3/8``, in powers of ``x``), two terms fewer than
    the series needs. No library call, so the loops over a tile's pixels vectorize (a call to
    ``exp`` would not)."""
    x = sigma * real(0.125) - real(0.375)
    if real(1.0) + real(1e-10) == real(1.0):  # float32 (a constant: the compiler drops the other branch)
        p = real(0.0009497848167316822)
        p = p * x - real(0.005760717502733511)
        p = p * x + real(0.028638645339577485)
        p = p * x - real(0.11454590462661626)
        p = p * x + real(0.34364454573478936)
        p = p * x - real(0.6872893183596708)
        p = p * x + real(0.6872892795526196)
    else:
        p = real(-1.1037208656681735e-10)
        p = p * x + real(1.4348371253686255e-09)
        p = p * x - real(1.7218045504423506e-08)
        p = p * x + real(1.8939850054865858e-07)
        p = p * x - real(1.8939850054865858e-06)
        p = p * x + real(1.7045865049379273e-05)
        p = p * x - real(0.00013636692039503418)
        p = p * x + real(0.0009545684427652392)
        p = p * x - real(0.005727410656591435)
        p = p * x + real(0.028637053282957178)
        p = p * x - real(0.11454821313182871)
        p = p * x + real(0.3436446393954861)
        p = p * x - real(0.6872892787909722)
        p = p * x + real(0.6872892787909722)
    p = p * p
    p = p * p
    return p * p


@njit(cache=True, inline="always")
def _ellipse_rows(my, reach, row_lo, row_hi):
    """Rows ``row0 .. row1`` (within ``[row_lo, row_hi]``) whose pixel centres may meet the ellipse
    of vertical half-size ``reach`` about ``my``."""
    row0 = max(row_lo, int(math.ceil(max(my - reach - 0.5, row_lo - 1.0))))
    row1 = min(row_hi, int(math.floor(min(my + reach - 0.5, row_hi + 1.0))))
    return row0, row1


@njit(cache=True, inline="always")
def _tile_of(t, tiles_x, tiles_y, tile_size, width, height):
    """(image, first column, first row, last column, last row) of global tile ``t``."""
    per_image = tiles_x * tiles_y
    b, local = t // per_image, t % per_image
    px0, py0 = (local % tiles_x) * tile_size, (local // tiles_x) * tile_size
    return b, px0, py0, min(px0 + tile_size, width) - 1, min(py0 + tile_size, height) - 1


TILE_MAX = 32  # the largest tile edge (the per-tile state below holds TILE_MAX^2 pixels per field)
# The compositing loops keep each tile's per-pixel state (transmittance, sums, stop position, pixel
# centres) as fields of ONE array a constant STATE_STRIDE apart: the compiler then proves the fields
# disjoint, where separate arrays cost ~30 run-time overlap tests before each fragment's vector loop.
# 16 more than TILE_MAX^2 so that the fields do not sit a multiple of 4 KiB apart (cache-set aliasing).
STATE_STRIDE = TILE_MAX * TILE_MAX + 16


def _field(index):
    """Start of field ``index`` in the tile state (uint64: index arithmetic stays unsigned)."""
    return np.uint64(index * STATE_STRIDE)


# forward state fields
F_TRANS, F_R, F_G, F_B, F_D, F_STOP, F_X, F_Y = (_field(i) for i in range(8))
# backward state fields
B_TRANS, B_BEHIND, B_GR, B_GG, B_GB, B_GD, B_GA, B_STOP, B_X, B_Y = (_field(i) for i in range(10))


@njit(cache=True, inline="always")
def _tile_state(fields, tile_size, x_at, y_at, real):
    """``[fields * STATE_STRIDE]`` (``real``): a tile's state, pixels row-major in each field; the pixel
    centres relative to the tile's corner written at fields ``x_at`` and ``y_at``, the rest uninitialised."""
    state = np.empty(fields * STATE_STRIDE, real)
    for p in range(tile_size * tile_size):
        state[x_at + np.uint64(p)] = real(p % tile_size) + real(0.5)
        state[y_at + np.uint64(p)] = real(p // tile_size) + real(0.5)
    return state


@njit(cache=True, parallel=True, fastmath={"contract"})
def composite_forward(tile_start, fragments, background, tile_size, tiles_x, tiles_y, width, height, real, out, walked,
                      rgb, depth_out, alpha_out):
    """``out [B, H, W, 5]`` (``real``): accumulated colour, depth and alpha (kept for the backward pass);
    ``walked [B, H, W]`` (int32): the list position at which each pixel stopped early (the list length
    when it did not); the render itself, ``rgb [B, H, W, 3] = colour + (1 - alpha) background``,
    ``depth_out [B, H, W]`` = accumulated depth / alpha (0 where ``alpha <= 1e-6``) and ``alpha_out
    [B, H, W]`` (written here, so that no tensor code assembles them). Every pixel is written, those of
    tiles without pairs too.

    ``fragments [R, FRAGMENT]`` (``real``, see :func:`pack_fragments`): the listed pairs, tile by tile,
    and the arithmetic is in ``real`` (float32 or float64). Fragment-major within a tile: each listed pair updates
    the tile's pixels in the rows that its ``alpha >= 1/255`` ellipse spans (contiguous in the
    row-major tile state), branch-free (selects instead of ``if``) so that the loop runs on SIMD
    lanes; the per-pixel decisions are those of a per-pixel walk of the list.
    """
    pixels = tile_size * tile_size
    zero, one, half = real(0.0), real(1.0), real(0.5)
    alpha_min, alpha_max, t_min, cap = real(ALPHA_MIN), real(ALPHA_MAX), real(TRANSMITTANCE_MIN), real(SIGMA_CAP)
    bg_r, bg_g, bg_b, depth_min = background[0], background[1], background[2], real(ALPHA_DEPTH_MIN)
    for t in prange(tile_start.shape[0] - 1):
        start, end = tile_start[t], tile_start[t + 1]
        count = np.int32(end - start)
        running = real(count)  # the stop field: the stopping position, count while running, -1 outside the image
        b, px0, py0, px1, py1 = _tile_of(t, tiles_x, tiles_y, tile_size, width, height)
        st = _tile_state(8, tile_size, F_X, F_Y, real)
        for p in range(pixels):
            q = np.uint64(p)
            st[F_TRANS + q] = one
            st[F_R + q] = st[F_G + q] = st[F_B + q] = st[F_D + q] = zero
            st[F_STOP + q] = real(-1.0)
        for py in range(py0, py1 + 1):
            for px in range(px0, px1 + 1):
                st[F_STOP + np.uint64((py - py0) * tile_size + (px - px0))] = running
        for k in range(count):
            k_real = real(k)  # exact: a tile lists far fewer than 2^24 entries
            e = start + k
            row0, row1 = _ellipse_rows(float(fragments[e, 1]), float(fragments[e, 10]), py0, py1)
            if row1 < row0:
                continue
            # unsigned indices: no negative-index wrap-around test, so the loop vectorizes (views would cost
            # two reference-count updates each per fragment)
            lo, hi = np.uint64((row0 - py0) * tile_size), np.uint64((row1 - py0 + 1) * tile_size)
            mx, my = fragments[e, 0] - real(px0), fragments[e, 1] - real(py0)
            a, bb, c, o = fragments[e, 2], fragments[e, 3], fragments[e, 4], fragments[e, 5]
            ha, hc = half * a, half * c
            col_r, col_g, col_b, depth = fragments[e, 6], fragments[e, 7], fragments[e, 8], fragments[e, 9]
            for j in range(lo, hi):
                dx, dy = st[F_X + j] - mx, st[F_Y + j] - my
                sigma = dx * (ha * dx + bb * dy) + hc * dy * dy
                alpha = min(alpha_max, o * _exp_neg(min(max(sigma, zero), cap), real))
                stop = st[F_STOP + j]
                live = (stop == running) & (alpha >= alpha_min)
                tr = st[F_TRANS + j]
                next_trans = tr * (one - alpha)
                ends = live & (next_trans <= t_min)
                use = live & (next_trans > t_min)
                # every field is stored unconditionally, as arithmetic on selects of values not loaded here: a
                # select of the loaded value becomes a masked store, which is slow on AMD Zen (2.x this loop)
                taken = alpha if use else zero
                w = taken * tr
                st[F_R + j] += w * col_r
                st[F_G + j] += w * col_g
                st[F_B + j] += w * col_b
                st[F_D + j] += w * depth
                st[F_TRANS + j] = tr * (one - taken)  # next_trans where used, tr (times 1) elsewhere
                # k where the fragment ends the pixel, else stop (exact: small integers); a min or select with
                # the loaded stop would become a masked store again
                st[F_STOP + j] = stop - (stop - k_real) * (one if ends else zero)
            if k % 16 == 15:  # checked now and then: a sum in the loop slows it
                done = True
                for p in range(pixels):
                    if st[F_STOP + np.uint64(p)] == running:
                        done = False
                        break
                if done:
                    break
        for py in range(py0, py1 + 1):
            for px in range(px0, px1 + 1):
                p = np.uint64((py - py0) * tile_size + (px - px0))
                alpha = one - st[F_TRANS + p]
                acc_r, acc_g, acc_b, acc_d = st[F_R + p], st[F_G + p], st[F_B + p], st[F_D + p]
                out[b, py, px, 0], out[b, py, px, 1], out[b, py, px, 2] = acc_r, acc_g, acc_b
                out[b, py, px, 3], out[b, py, px, 4] = acc_d, alpha
                walked[b, py, px] = np.int32(st[F_STOP + p])
                clear = one - alpha
                rgb[b, py, px, 0] = acc_r + clear * bg_r
                rgb[b, py, px, 1] = acc_g + clear * bg_g
                rgb[b, py, px, 2] = acc_b + clear * bg_b
                depth_out[b, py, px] = acc_d / alpha if alpha > depth_min else zero
                alpha_out[b, py, px] = alpha


@njit(cache=True, fastmath={"reassoc", "contract"}, error_model="numpy")
def _backward_tile(t, tile_start, fragments, background, tile_size, tiles_x, tiles_y, width, height, real, out, walked,
                   depth_out, g_rgb, g_depth, g_alpha, grad_listed, grad_background):
    """Tile ``t`` of :func:`composite_backward`."""
    zero, one, half = real(0.0), real(1.0), real(0.5)
    alpha_min, alpha_max, cap = real(ALPHA_MIN), real(ALPHA_MAX), real(SIGMA_CAP)
    bg_r, bg_g, bg_b, depth_min = background[0], background[1], background[2], real(ALPHA_DEPTH_MIN)
    start, end = tile_start[t], tile_start[t + 1]
    for r in range(start, end):
        for col in range(GRADIENT):
            grad_listed[r, col] = zero
    b, px0, py0, px1, py1 = _tile_of(t, tiles_x, tiles_y, tile_size, width, height)
    st = _tile_state(10, tile_size, B_X, B_Y, real)
    for p in range(tile_size * tile_size):
        q = np.uint64(p)
        st[B_TRANS + q] = one
        st[B_BEHIND + q] = st[B_GR + q] = st[B_GG + q] = st[B_GB + q] = st[B_GD + q] = st[B_GA + q] = zero
        st[B_STOP + q] = zero  # 0 outside the image: no fragment is composited there
    last = 0
    bg_gr = bg_gg = bg_gb = zero
    gradient_here = False  # a loss over some pixels only (the refiner's mask) leaves whole tiles without gradient
    for py in range(py0, py1 + 1):
        for px in range(px0, px1 + 1):
            p = np.uint64((py - py0) * tile_size + (px - px0))
            # rgb = colour + (1 - alpha) background, depth = accumulated depth / alpha (above 1e-6)
            g0, g1, g2 = g_rgb[b, py, px, 0], g_rgb[b, py, px, 1], g_rgb[b, py, px, 2]
            alpha = out[b, py, px, 4]
            clear = one - alpha
            bg_gr += clear * g0
            bg_gg += clear * g1
            bg_gb += clear * g2
            g4 = g_alpha[b, py, px] - (g0 * bg_r + g1 * bg_g + g2 * bg_b)
            g3 = zero
            if alpha > depth_min:
                g3 = g_depth[b, py, px] / alpha
                g4 -= g3 * depth_out[b, py, px]
            st[B_GR + p], st[B_GG + p], st[B_GB + p], st[B_GD + p], st[B_GA + p] = g0, g1, g2, g3, g4
            gradient_here |= (g0 != zero) | (g1 != zero) | (g2 != zero) | (g3 != zero) | (g4 != zero)  # NaN counts
            st[B_BEHIND + p] = (out[b, py, px, 0] * g0 + out[b, py, px, 1] * g1 + out[b, py, px, 2] * g2
                                + out[b, py, px, 3] * g3 + out[b, py, px, 4] * g4)
            stopped = walked[b, py, px]
            st[B_STOP + p] = real(stopped)
            last = max(last, stopped)
    grad_background[t, 0], grad_background[t, 1], grad_background[t, 2] = bg_gr, bg_gg, bg_gb
    if not gradient_here:  # every entry's gradient is 0: its rows were zeroed above
        return
    for k in range(last):
        k_real = real(k)
        e = start + k
        row0, row1 = _ellipse_rows(float(fragments[e, 1]), float(fragments[e, 10]), py0, py1)
        if row1 < row0:
            continue
        lo, hi = np.uint64((row0 - py0) * tile_size), np.uint64((row1 - py0 + 1) * tile_size)  # as in the forward
        mx, my = fragments[e, 0] - real(px0), fragments[e, 1] - real(py0)
        a, bb, c, o = fragments[e, 2], fragments[e, 3], fragments[e, 4], fragments[e, 5]
        ha, hc = half * a, half * c
        col_r, col_g, col_b, depth = fragments[e, 6], fragments[e, 7], fragments[e, 8], fragments[e, 9]
        # sums over the pixels: weights . grads, d/dopacity, d_sigma times dx, dy, dx^2, dx dy, dy^2
        s_r = s_g = s_b = s_d = s_o = s_x = s_y = s_xx = s_xy = s_yy = zero
        for j in range(lo, hi):
            dx, dy = st[B_X + j] - mx, st[B_Y + j] - my
            sigma = dx * (ha * dx + bb * dy) + hc * dy * dy
            falloff = _exp_neg(min(max(sigma, zero), cap), real)
            raw = o * falloff
            alpha = min(alpha_max, raw)
            live = (k_real < st[B_STOP + j]) & (alpha >= alpha_min)
            tr = st[B_TRANS + j]
            w = alpha * tr if live else zero
            gr, gg, gb, gd = st[B_GR + j], st[B_GG + j], st[B_GB + j], st[B_GD + j]
            f_dot_g = col_r * gr + col_g * gg + col_b * gb + depth * gd + st[B_GA + j]
            rest = st[B_BEHIND + j] - w * f_dot_g
            st[B_BEHIND + j] = rest
            keep = one - alpha
            # dL/dalpha; 0 at the 0.99 clamp, where alpha does not depend on the Gaussian
            d_alpha = tr * f_dot_g - rest / keep if live & (raw < alpha_max) else zero
            s_r += w * gr
            s_g += w * gg
            s_b += w * gb
            s_d += w * gd
            s_o += d_alpha * falloff
            d_sigma = -d_alpha * alpha
            s_x += d_sigma * dx
            s_y += d_sigma * dy
            s_xx += d_sigma * dx * dx
            s_xy += d_sigma * dx * dy
            s_yy += d_sigma * dy * dy
            st[B_TRANS + j] = tr * (keep if live else one)  # no select of the loaded tr: see composite_forward
        # d = pixel - mean: d sigma / d mean = -(conic d)
        grad_listed[e, 0], grad_listed[e, 1] = -(a * s_x + bb * s_y), -(bb * s_x + c * s_y)
        grad_listed[e, 2], grad_listed[e, 3], grad_listed[e, 4] = half * s_xx, s_xy, half * s_yy
        grad_listed[e, 5], grad_listed[e, 6], grad_listed[e, 7] = s_o, s_r, s_g
        grad_listed[e, 8], grad_listed[e, 9] = s_b, s_d


# The parallel loop only calls the per-tile function: compiled on its own (error_model="numpy": no zero-division
# test on rest / keep), its loop over the pixels runs ~12 % faster than the same body inside the prange loop.
@njit(cache=True, parallel=True)
def composite_backward(tile_start, fragments, background, tile_size, tiles_x, tiles_y, width, height, real, out, walked,
                       depth_out, g_rgb, g_depth, g_alpha, grad_listed, grad_background):
    """``grad_listed [R, GRADIENT]`` (``real``, every row written): the gradient of each listed (tile,
    pair) entry (``fragments`` as in :func:`composite_forward`), and ``grad_background [tiles, 3]``
    (``real``) each tile's part of the background's, from the gradients of
    :func:`composite_forward`'s render ``g_rgb [B, H, W, 3]``, ``g_depth``, ``g_alpha [B, H, W]``
    (zeros for an output without gradient), first turned into the gradient of its ``out`` per pixel.
    Then the same branch-free fragment-major walk, each pair's gradient summed over the tile's
    pixels in registers (``reassoc``: those sums may be vectorized); a tile none of whose pixels has a
    gradient (outside the refiner's mask) is not walked, its entries' gradients are 0. The part
    of ``out . g`` behind a fragment is ``out . g`` less the running sum of the fragments before it."""
    for t in prange(tile_start.shape[0] - 1):
        _backward_tile(t, tile_start, fragments, background, tile_size, tiles_x, tiles_y, width, height, real, out,
                       walked, depth_out, g_rgb, g_depth, g_alpha, grad_listed, grad_background)
