"""Front-to-back compositing of padded tile blocks as a ``torch.autograd.Function``.

Layout (see :mod:`rasterize`): a block holds ``T`` tiles, each with up to ``K`` Gaussians in depth
order (padded); ``P = tile_size^2`` pixels per tile. In tile-centred pixel coordinates ``(X, Y)``
the exponent of a Gaussian, ``log(o) - d^T conic d / 2``, is a quadratic in ``(X, Y)``; with the
basis ``[1, X, Y, X^2, XY, Y^2]`` (the same ``[P, 6]`` matrix for every tile) evaluating every
Gaussian at every pixel of its tile is one matrix product ``coef [T*K, 6] @ basis^T [6, P]``, and the
gradient with respect to the coefficients is the product ``dL/dexponent [T*K, P] @ basis``.

Per pixel, with ``alpha_k = min(0.99, exp(exponent))`` (0 below 1/255), ``T_k = prod_{j<k} (1 - alpha_j)``
and ``w_k = alpha_k T_k`` (0 from the early stop on), the outputs are ``sum_k w_k f_k`` for the
features ``f`` (colour, depth, 1). The backward pass uses

    dL/dalpha_k = T_k (f_k . g) - (sum_{j > k} w_j (f_j . g)) / (1 - alpha_k)

with the suffix sum as a reverse cumulative sum along ``K``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

ALPHA_MIN = 1.0 / 255.0  # fragments below this opacity are skipped
ALPHA_MAX = 0.99
LOG_ALPHA_MAX = math.log(ALPHA_MAX)
EXPONENT_FLOOR = -30.0  # below log(1/255) and log(1e-4); exp of it is far from subnormal
TRANSMITTANCE_MIN = 1e-4  # a fragment that would push T to or below this ends the pixel's compositing


def tile_basis(tile_size: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``[P, 6]`` rows ``[1, X, Y, X^2, XY, Y^2]`` of the pixel centres relative to the tile centre (row-major)."""
    offs = torch.arange(tile_size, dtype=dtype, device=device) + 0.5 - 0.5 * tile_size
    X = offs.repeat(tile_size)
    Y = offs.repeat_interleave(tile_size)
    return torch.stack([torch.ones_like(X), X, Y, X * X, X * Y, Y * Y], -1)


def exponent_coefficients(
    means_local: torch.Tensor,  # [..., 2] projected means relative to their tile's centre
    conics: torch.Tensor,  # [..., 3] (a, b, c)
    log_opacities: torch.Tensor,  # [...]
) -> torch.Tensor:
    """``[..., 6]`` coefficients of ``log(o) - sigma`` on the basis of :func:`tile_basis`."""
    mx, my = means_local.unbind(-1)
    a, b, c = conics.unbind(-1)
    ha, hc = 0.5 * a, 0.5 * c
    const = log_opacities - (ha * mx * mx + b * mx * my + hc * my * my)
    return torch.stack([const, a * mx + b * my, b * mx + c * my, -ha, -b, -hc], -1)


def _below(value: float, dtype: torch.dtype) -> float:
    """The largest ``dtype`` number below ``value``: ``threshold(x, _below(v), 0)`` keeps ``x >= v``."""
    return torch.nextafter(torch.tensor(value, dtype=dtype), torch.tensor(0.0, dtype=dtype)).item()


def _composite_forward(coef, basis, features):
    """One block: ``coef [T, K, 6]``, ``features [T, K, F]`` -> (out ``[T, P, F]``, alpha, weight ``[T, K, P]``)."""
    T, K, _ = coef.shape
    P = basis.shape[0]
    exponent = torch.mm(coef.reshape(T * K, 6), basis.t()).reshape(T, K, P)
    # alpha = min(0.99, o exp(-sigma)), 0 below 1/255; the clamp is taken on the exponent, and its
    # floor (far below log(1/255)) keeps exp away from subnormal numbers, which are very slow on CPUs
    alpha = F.threshold(exponent.clamp_(EXPONENT_FLOOR, LOG_ALPHA_MAX).exp_(), _below(ALPHA_MIN, coef.dtype), 0.0)
    one_minus = 1.0 - alpha
    # transmittance after each Gaussian, by a scan in the log domain (cumprod would run into subnormals)
    t_incl = torch.cumsum(torch.log(one_minus), dim=1).clamp_(min=EXPONENT_FLOOR).exp_()
    # transmittance before each Gaussian, 0 from the early stop on (T is non-increasing along K)
    t_used = F.threshold(t_incl, TRANSMITTANCE_MIN, 0.0).div_(one_minus)
    weight = t_used.mul_(alpha)  # [T, K, P]
    out = torch.bmm(weight.transpose(1, 2), features)  # [T, P, F]
    return out, alpha, weight


def _composite_backward(grad_out, basis, features, alpha, weight):
    """One block: (grad of coef ``[T, K, 6]``, grad of features ``[T, K, F]``) from grad of out ``[T, P, F]``."""
    T, K, P = alpha.shape
    grad_features = torch.bmm(weight, grad_out)  # [T, K, F]
    contrib = torch.bmm(features, grad_out.transpose(1, 2)).mul_(weight)  # [T, K, P]: w (f . g)
    scan = torch.cumsum(contrib, dim=1)
    total = scan[:, -1:, :].clone()
    suffix = scan.neg_().add_(total)  # sum over the Gaussians behind, same pixel (in place)
    # dL/dexponent = alpha dL/dalpha = w (f . g) - suffix alpha / (1 - alpha) where alpha = o exp(-sigma)
    # (between 1/255 and the 0.99 clamp); skipped fragments have alpha = w = 0 already
    d_exponent = contrib.sub_(suffix.mul_(alpha / (1.0 - alpha))).masked_fill_(alpha >= ALPHA_MAX, 0.0)
    grad_coef = torch.mm(d_exponent.reshape(T * K, P), basis).reshape(T, K, 6)
    return grad_coef, grad_features


class CompositeBlocks(torch.autograd.Function):
    """Composite all blocks in one autograd node (so that the gradients of the per-slot inputs are
    assembled once, not once per block).

    Inputs: ``coef [S, 6]`` and ``features [S, F]`` of all slots, block after block, block ``b``
    holding ``T_b x K_b`` slots in tile-major order; ``basis [P, 6]``; ``shapes``: the ``(T_b, K_b)``.
    Output: ``[sum T_b, P, F]``, the blocks' tiles in order.
    """

    @staticmethod
    def forward(ctx, coef, basis, features, shapes):
        outs, saved, start = [], [], 0
        for T, K in shapes:
            end = start + T * K
            out, alpha, weight = _composite_forward(coef[start:end].reshape(T, K, 6), basis, features[start:end].reshape(T, K, -1))
            outs.append(out)
            saved.append((alpha, weight))
            start = end
        ctx.save_for_backward(basis, features)
        ctx.blocks = saved
        ctx.shapes = shapes
        return torch.cat(outs) if outs else features.new_zeros(0, basis.shape[0], features.shape[1])

    @staticmethod
    def backward(ctx, grad_out):
        basis, features = ctx.saved_tensors
        grad_coef = torch.empty(features.shape[0], 6, dtype=features.dtype, device=features.device)
        grad_features = torch.empty_like(features)
        start, tile_start = 0, 0
        for (T, K), (alpha, weight) in zip(ctx.shapes, ctx.blocks):
            end = start + T * K
            g_coef, g_feat = _composite_backward(
                grad_out[tile_start : tile_start + T], basis, features[start:end].reshape(T, K, -1), alpha, weight
            )
            grad_coef[start:end] = g_coef.reshape(T * K, 6)
            grad_features[start:end] = g_feat.reshape(T * K, -1)
            start, tile_start = end, tile_start + T
        ctx.blocks = None
        return grad_coef, None, grad_features, None
