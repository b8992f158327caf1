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

import torch

ALPHA_MIN = 1.0 / 255.0  # fragments below this opacity are skipped
ALPHA_MAX = 0.99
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


class CompositeBlocks(torch.autograd.Function):
    """``out [T, P, F] = sum_k w[t, k, p] f[t, k, :]`` from ``coef [T, K, 6]``, ``basis [P, 6]``, ``features [T, K, F]``."""

    @staticmethod
    def forward(ctx, coef, basis, features):
        T, K, _ = coef.shape
        P = basis.shape[0]
        vis = torch.matmul(coef.reshape(T * K, 6), basis.T).reshape(T, K, P).exp_()  # o exp(-sigma)
        alpha = vis.clamp(max=ALPHA_MAX).masked_fill_(vis < ALPHA_MIN, 0.0)
        del vis
        t_incl = torch.cumprod(1.0 - alpha, dim=1)  # transmittance after each Gaussian
        t_used = torch.empty_like(t_incl)  # transmittance before it; 0 from the early stop on
        t_used[:, :1] = 1.0
        t_used[:, 1:] = t_incl[:, :-1]
        t_used.masked_fill_(t_incl <= TRANSMITTANCE_MIN, 0.0)
        del t_incl
        out = torch.bmm((alpha * t_used).transpose(1, 2), features)  # [T, P, F]
        ctx.save_for_backward(basis, features, alpha, t_used)
        return out

    @staticmethod
    def backward(ctx, grad_out):
        basis, features, alpha, t_used = ctx.saved_tensors
        T, K, P = alpha.shape
        weight = alpha * t_used
        grad_features = torch.bmm(weight, grad_out)  # [T, K, F]
        contrib = torch.bmm(features, grad_out.transpose(1, 2)).mul_(weight)  # [T, K, P]: w (f . g)
        suffix = torch.cumsum(contrib, dim=1)
        suffix = suffix[:, -1:, :] - suffix  # sum over the Gaussians behind, same pixel
        # dL/dexponent = alpha dL/dalpha = w (f . g) - suffix alpha / (1 - alpha) where alpha = vis
        # (between 1/255 and the 0.99 clamp); skipped fragments have alpha = w = 0 already
        d_exponent = contrib.sub_(suffix.mul_(alpha / (1.0 - alpha))).masked_fill_(alpha >= ALPHA_MAX, 0.0)
        grad_coef = torch.matmul(d_exponent.reshape(T * K, P), basis).reshape(T, K, 6)
        return grad_coef, None, grad_features
