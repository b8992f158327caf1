"""Front-to-back compositing of padded tile blocks as a ``torch.autograd.Function``.

Layout (see :mod:`rasterize`): a block holds ``T`` tiles, each with up to ``K`` Gaussians in depth
order (padded); ``P = tile_size^2`` pixels per tile. In tile-centred pixel coordinates ``(X, Y)``
the exponent of a Gaussian, ``log(o) - d^T conic d / 2``, is a quadratic in ``(X, Y)``; with the
basis ``[1, X, Y, X^2, XY, Y^2]`` (the same ``[P, 6]`` matrix for every tile) evaluating every
Gaussian at every pixel of its tile is one batched product ``basis [P, 6] @ coef^T [T, 6, K]``, and
the gradient with respect to the coefficients is ``basis^T @ dL/dexponent [T, P, K]``.

CPU costs that shaped the code: the ``[T, P, K]`` tensors are the hot data, so ops run in place
where they can; comparisons and masked fills are several times dearer than arithmetic and are
avoided; ``exp`` of very negative numbers (underflow, -inf) leaves the fast vector path.

Per pixel, with ``alpha_k = min(0.99, exp(exponent))`` (0 below 1/255), ``T_k = prod_{j<k} (1 - alpha_j)``
and ``w_k = alpha_k T_k`` (0 from the early stop on), the outputs are ``sum_k w_k f_k`` for the
features ``f`` (colour, depth, 1). The backward pass uses

    dL/dalpha_k = T_k (f_k . g) - (sum_{j > k} w_j (f_j . g)) / (1 - alpha_k)

with the suffix sum as a reverse cumulative sum along ``K``.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F

ALPHA_MIN = 1.0 / 255.0  # fragments below this opacity are skipped
ALPHA_MAX = 0.99
LOG_ALPHA_MAX = math.log(ALPHA_MAX)
EXPONENT_FLOOR = -30.0  # below log(1/255) and log(1e-4); exp of it is far from subnormal
TRANSMITTANCE_MIN = 1e-4  # a fragment that would push T below this ends the pixel's compositing
LOG_TRANSMITTANCE_MIN = math.log(TRANSMITTANCE_MIN)
STOPPED_LOG_T = 2.0 * EXPONENT_FLOOR  # log transmittance given to the fragments after the early stop


def tile_basis(tile_size: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``[P, 6]`` rows ``[1, X, Y, X^2, XY, Y^2]`` of the pixel centres relative to the tile centre (row-major)."""
    offs = torch.arange(tile_size, dtype=dtype, device=device) + 0.5 - 0.5 * tile_size
    X = offs.repeat(tile_size)
    Y = offs.repeat_interleave(tile_size)
    return torch.stack([torch.ones_like(X), X, Y, X * X, X * Y, Y * Y], -1)


def exponent_coefficients(
    means_local: torch.Tensor,  # [2, S] projected means relative to their tile's centre
    conics: torch.Tensor,  # [3, S] (a, b, c)
    log_opacities: torch.Tensor,  # [S]
) -> torch.Tensor:
    """``[6, S]`` coefficients of ``log(o) - sigma`` on the basis of :func:`tile_basis`.

    Per-slot data is laid out attribute-major (``[attributes, S]``): every op then runs over
    contiguous rows, several times faster on CPU than over the columns of an ``[S, attributes]`` table.
    """
    mx, my = means_local
    a, b, c = conics
    ha, hc = 0.5 * a, 0.5 * c
    const = log_opacities - (ha * mx * mx + b * mx * my + hc * my * my)
    return torch.stack([const, a * mx + b * my, b * mx + c * my, -ha, -b, -hc])


def exponent_coefficients_backward(
    means_local: torch.Tensor,  # [2, S]
    conics: torch.Tensor,  # [3, S]
    coef: torch.Tensor,  # [6, S] from exponent_coefficients
    grad_coef: torch.Tensor,  # [6, S]
    out: torch.Tensor | None = None,  # [6, S], written in place when given
) -> torch.Tensor:
    """``[6, S]`` gradient with respect to (mean x, mean y, a, b, c, log opacity) of :func:`exponent_coefficients`.

    With ``coef = [lo - q(m), a mx + b my, b mx + c my, -a/2, -b, -c/2]``:
    d/dm = -g0 (coef1, coef2) + (a g1 + b g2, b g1 + c g2), d/da = -g0 mx^2/2 + g1 mx - g3/2,
    d/db = -g0 mx my + g1 my + g2 mx - g4, d/dc = -g0 my^2/2 + g2 my - g5/2, d/dlo = g0.
    """
    mx, my = means_local
    a, b, c = conics
    g0, g1, g2, g3, g4, g5 = grad_coef
    half_g0 = 0.5 * g0
    return torch.stack([
        a * g1 + b * g2 - g0 * coef[1],
        b * g1 + c * g2 - g0 * coef[2],
        (g1 - half_g0 * mx) * mx - 0.5 * g3,
        g1 * my + g2 * mx - g0 * mx * my - g4,
        (g2 - half_g0 * my) * my - 0.5 * g5,
        g0,
    ], out=out)


@functools.lru_cache(maxsize=None)
def _below(value: float, dtype: torch.dtype) -> float:
    """The largest ``dtype`` number below ``value``: ``threshold(x, _below(v), 0)`` keeps ``x >= v``."""
    return torch.nextafter(torch.tensor(value, dtype=dtype), torch.tensor(0.0, dtype=dtype)).item()


def _composite_forward(coef, basis, features):
    """One block: ``coef [T, K, 6]``, ``features [T, K, F]`` -> (out ``[T, P, F]``, and for the
    backward pass the odds ``alpha / (1 - alpha)`` and the weights, each ``[T, P, K]``).

    The per-pixel work is laid out ``[T, P, K]`` (depth order last): the scans along ``K`` then run
    over contiguous memory, about 2.5x faster on CPU than along a middle dimension. Each op works
    in place where it can: a block is a few MB, and every fresh tensor is another trip through memory.
    """
    exponent = torch.matmul(basis, coef.transpose(1, 2))  # [T, P, K]
    # alpha = min(0.99, o exp(-sigma)), 0 below 1/255; the clamp is taken on the exponent, and its
    # floor (far below log(1/255)) keeps exp away from subnormal numbers, which are very slow on CPUs
    alpha = F.threshold(exponent.clamp_(EXPONENT_FLOOR, LOG_ALPHA_MAX).exp_(), _below(ALPHA_MIN, coef.dtype), 0.0, inplace=True)
    one_minus = torch.rsub(alpha, 1.0)
    # log transmittance after each Gaussian, by a scan in the log domain (cumprod would run into subnormals)
    log_t_incl = torch.cumsum(torch.log(one_minus), dim=2)
    odds = torch.div(alpha, one_minus, out=one_minus)  # alpha / (1 - alpha), also what the backward needs
    # weight = alpha T_before = T_after alpha / (1 - alpha); from the early stop on (where the
    # transmittance after the Gaussian is at or below 1e-4; it is non-increasing along K) T_after
    # is exp(STOPPED_LOG_T) < 1e-26: nothing in float32 sums, and unlike exp(-inf) or an
    # underflowing exp it stays on the CPU's fast exp path (those are 30-50x slower)
    weight = F.threshold(log_t_incl, LOG_TRANSMITTANCE_MIN, STOPPED_LOG_T, inplace=True).exp_().mul_(odds)  # [T, P, K]
    out = torch.bmm(weight, features)  # [T, P, F]
    return out, (odds, weight)


def clamped_fragments(
    coef: torch.Tensor,  # [6, S]
    means_local: torch.Tensor,  # [2, S] relative to the tile centre
    conics: torch.Tensor,  # [3, S]
    log_opacities: torch.Tensor,  # [S]
    basis: torch.Tensor,  # [P, 6]
) -> tuple[torch.Tensor, torch.Tensor]:
    """(slot ``[n]``, pixel ``[n]``), ascending, of the fragments whose alpha is held at the 0.99 clamp.

    Only Gaussians with opacity >= 0.99 can reach the clamp (the exponent peaks at log o), and
    then only inside the small ellipse ``sigma <= log(o / 0.99)`` (0.14 sigma for o = 1): slots
    whose ellipse's bounding box holds no pixel centre of their tile are dropped first, the few
    others are evaluated at every pixel. A dense mask over every block would cost a fifth of the
    backward pass, and maps of opaque Gaussians have many candidates.
    """
    candidates = (log_opacities >= LOG_ALPHA_MAX).nonzero()[:, 0]
    margin = log_opacities.index_select(0, candidates) - LOG_ALPHA_MAX  # sigma bound of the clamped region
    mx, my = means_local.index_select(1, candidates)
    a, b, c = conics.index_select(1, candidates)
    det = a * c - b * b
    # bounding box of d^T conic d / 2 <= margin: half sizes sqrt(2 margin cov_ii), cov = conic^-1
    half = (2.0 * margin / det).sqrt()
    limit = 0.5 * (math.isqrt(basis.shape[0]) - 1)  # pixel centres of a tile: -limit .. limit, step 1
    near_x = (torch.floor(mx + 0.5 + limit) - limit).clamp(-limit, limit)  # the pixel-centre column nearest the mean
    near_y = (torch.floor(my + 0.5 + limit) - limit).clamp(-limit, limit)
    slack = 1e-4
    reach = ((near_x - mx).abs() <= half * c.sqrt() + slack) & ((near_y - my).abs() <= half * a.sqrt() + slack)
    candidates = candidates[reach]
    slot, pixel = (torch.matmul(coef.index_select(1, candidates).t(), basis.t()) >= LOG_ALPHA_MAX).nonzero(as_tuple=True)
    return candidates.index_select(0, slot), pixel


def _composite_backward(grad_out, basis, features, clamped, odds, weight):
    """One block: (grad of coef ``[T, K, 6]``, grad of features ``[T, K, F]``) from grad of out ``[T, P, F]``;
    ``clamped``: (tile, pixel, slot) indices of the block's fragments at the 0.99 alpha clamp, or None."""
    grad_features = torch.bmm(weight.transpose(1, 2), grad_out)  # [T, K, F]
    contrib = torch.bmm(grad_out, features.transpose(1, 2)).mul_(weight)  # [T, P, K]: w (f . g)
    scan = torch.cumsum(contrib, dim=2)
    minus_suffix = scan.sub_(scan[..., -1:].clone())  # -(sum over the Gaussians behind, same pixel)
    # dL/dexponent = alpha dL/dalpha = w (f . g) - suffix alpha / (1 - alpha) where alpha = o exp(-sigma)
    # (between 1/255 and the 0.99 clamp); skipped fragments have alpha = w = 0 already
    d_exponent = contrib.addcmul_(minus_suffix, odds)
    if clamped is not None:  # clamped fragments (alpha = 0.99) have no gradient
        d_exponent.index_put_(clamped, d_exponent.new_zeros(()))
    grad_coef = torch.matmul(basis.t(), d_exponent).transpose(1, 2)  # [T, K, 6]
    return grad_coef, grad_features


class CompositeBlocks(torch.autograd.Function):
    """Composite all blocks in one autograd node, from the per-slot Gaussian rows to the tile
    pixels (so that the gradients of the slots are assembled once, in closed form, not through a
    graph of slices and per-block pieces).

    Inputs: ``slots [6 + F, S]`` = (mean x, mean y, conic a, b, c, log opacity, features) of all
    slots, attribute-major, block after block, block ``b`` holding ``T_b x K_b`` slots in
    tile-major order; ``centres [2, S]``: the pixel centre of each slot's tile (no gradient);
    ``basis [P, 6]``; ``shapes``: the ``(T_b, K_b)``. Output: ``[sum T_b, P, F]``, the blocks'
    tiles in order.
    """

    @staticmethod
    def forward(ctx, slots, centres, basis, shapes):
        means_local = slots[0:2] - centres
        coef = exponent_coefficients(means_local, slots[2:5], slots[5])  # [6, S]
        features = slots[6:]
        # without a backward pass to come (no_grad renders) the per-block tensors are dropped at
        # once, so the next block reuses their memory
        keep = ctx.needs_input_grad[0]
        outs, saved, start = [], [], 0
        for T, K in shapes:
            end = start + T * K
            out, for_backward = _composite_forward(_block(coef, start, T, K), basis, _block(features, start, T, K))
            outs.append(out)
            if keep:
                saved.append(for_backward)
            del for_backward
            start = end
        if keep:
            ctx.save_for_backward(slots, means_local, coef, basis)
        ctx.blocks = saved
        ctx.shapes = shapes
        return torch.cat(outs) if outs else slots.new_zeros(0, basis.shape[0], features.shape[0])

    @staticmethod
    def backward(ctx, grad_out):
        slots, means_local, coef, basis = ctx.saved_tensors
        features = slots[6:]
        grad_coef = torch.empty_like(coef)
        grad_slots = torch.empty_like(slots)
        clamp_slot, clamp_pixel = clamped_fragments(coef, means_local, slots[2:5], slots[5], basis)
        block_starts = torch.tensor([0] + [T * K for T, K in ctx.shapes], device=coef.device).cumsum(0)
        clamp_bounds = torch.searchsorted(clamp_slot, block_starts).tolist()
        start, tile_start = 0, 0
        for b, ((T, K), for_backward) in enumerate(zip(ctx.shapes, ctx.blocks)):
            lo, hi = clamp_bounds[b], clamp_bounds[b + 1]
            clamped = None
            if hi > lo:
                local = clamp_slot[lo:hi] - start
                clamped = (local.div(K, rounding_mode="floor"), clamp_pixel[lo:hi], local.remainder(K))
            g_coef, g_feat = _composite_backward(
                grad_out[tile_start : tile_start + T], basis, _block(features, start, T, K), clamped, *for_backward
            )
            _block(grad_coef, start, T, K).copy_(g_coef)
            _block(grad_slots[6:], start, T, K).copy_(g_feat)
            start, tile_start = start + T * K, tile_start + T
        ctx.blocks = None
        exponent_coefficients_backward(means_local, slots[2:5], coef, grad_coef, out=grad_slots[:6])
        return grad_slots, None, None, None


def _block(rows: torch.Tensor, start: int, T: int, K: int) -> torch.Tensor:
    """``[T, K, A]`` view of the slots ``start .. start + T K`` of attribute-major ``rows [A, S]``."""
    return rows[:, start : start + T * K].unflatten(1, (T, K)).permute(1, 2, 0)
