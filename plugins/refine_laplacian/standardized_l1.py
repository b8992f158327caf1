"""The refinement's per-iteration loss as one autograd node with compiled forward and backward.

The loss (Eq. photo_loss with the Laplacian mask's standardisation) is the weighted channel-mean L1
between the per-channel standardised render and the standardised query. Written with tensor
operations (``refiner.standardize`` and the L1), autograd records a dozen image-sized nodes per
iteration, and loss plus backward cost about a fifth of a CPU iteration. Here both passes are two
numba loops over the masked pixels only (about half of the image): the same value and gradient
(:class:`StandardizedL1`'s docstring derives the backward; the tests hold it to the tensor version).
CPU tensors only; the refiner keeps the tensor version for other devices and for the options this
does not cover.

The kernels compile on first use (a few seconds per dtype) into numba's cache (beside this file,
else numba's user-wide cache or ``NUMBA_CACHE_DIR``); they are serial, so numba's threading layer
is not involved.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit

STD_EPS = 1e-6  # added to the variance (here and in refiner.standardize, the tensor version)


@njit(cache=True, fastmath={"reassoc", "contract"}, error_model="numpy")  # NaN and inf propagate (the refiner stops on them)
def _forward_kernel(render, index, weights, query, standardized, sign, std):
    """Loss of ``render [N, 3]`` (a flat image) at the pixels ``index [P]`` with ``weights [P]`` (sum 1)
    against ``query [P, 3]``; writes the standardised render ``standardized [P, 3]``, the sign of its
    difference to the query ``sign [P, 3]`` and the per-channel ``std [3]``. Sums in float64."""
    count = index.shape[0]
    m0 = m1 = m2 = q0 = q1 = q2 = 0.0  # weighted sums of x and x^2 (float64: no cancellation for colours)
    for p in range(count):
        i, w = index[p], weights[p]
        x0, x1, x2 = float(render[i, 0]), float(render[i, 1]), float(render[i, 2])
        m0 += w * x0
        m1 += w * x1
        m2 += w * x2
        q0 += w * x0 * x0
        q1 += w * x1 * x1
        q2 += w * x2 * x2
    std[0] = math.sqrt(max(q0 - m0 * m0, 0.0) + STD_EPS)
    std[1] = math.sqrt(max(q1 - m1 * m1, 0.0) + STD_EPS)
    std[2] = math.sqrt(max(q2 - m2 * m2, 0.0) + STD_EPS)
    means, inverse = (m0, m1, m2), (1.0 / std[0], 1.0 / std[1], 1.0 / std[2])
    loss = 0.0
    for p in range(count):
        i = index[p]
        row = 0.0
        for c in range(3):
            s = (render[i, c] - means[c]) * inverse[c]
            standardized[p, c] = s
            d = s - query[p, c]
            sign[p, c] = (d > 0) - (d < 0)
            row += abs(d)
        loss += weights[p] * row
    return loss / 3.0


@njit(cache=True, fastmath={"reassoc", "contract"}, error_model="numpy")  # NaN and inf propagate (the refiner stops on them)
def _backward_kernel(grad, index, weights, standardized, sign, std, image_grad):
    """Writes ``dL/d render`` at the pixels ``index`` of ``image_grad [N, 3]`` (zero elsewhere, as
    allocated) for the incoming gradient ``grad`` of the loss."""
    count = index.shape[0]
    scale = grad / 3.0
    through_mean = np.zeros(3)
    through_std = np.zeros(3)
    for p in range(count):
        w = weights[p] * scale
        for c in range(3):
            g = sign[p, c] * w
            through_mean[c] += g
            through_std[c] += g * standardized[p, c]
    inverse = 1.0 / std
    for p in range(count):
        i, w = index[p], weights[p]
        for c in range(3):
            g = sign[p, c] * w * scale
            image_grad[i, c] = (g - w * (through_mean[c] + standardized[p, c] * through_std[c])) * inverse[c]


class StandardizedL1(torch.autograd.Function):
    """``(render [h, w, 3], index [P], weights [P], query [P, 3])`` -> ``sum_p w_p mean_c |x̂_pc - q_pc|``
    with ``x̂ = (x - mu) / sigma`` per channel over the gathered pixels ``x = render[index]``
    (``mu = sum_p w_p x_p``, ``sigma^2 = sum_p w_p (x_p - mu)^2 + 1e-6``; ``weights`` sum to 1).

    Backward, with ``g_p = w_p sign(x̂_p - q_p) / 3`` times the incoming gradient:
    ``dL/dx_p = (g_p - w_p sum_q g_q - w_p x̂_p sum_q g_q x̂_q) / sigma``, the two sums being the
    paths through ``mu`` and ``sigma`` (``d sigma / d x_p = w_p x̂_p``); zero off the mask.
    """

    @staticmethod
    def forward(ctx, render, index, weights, query):
        dtype = render.dtype
        values = render.detach().contiguous().reshape(-1, 3).numpy()
        standardized, sign = np.empty(query.shape, values.dtype), np.empty(query.shape, values.dtype)
        std = np.empty(3)
        loss = _forward_kernel(values, index.numpy(), weights.numpy(), query.numpy(), standardized, sign, std)
        ctx.state = (index.numpy(), weights.numpy(), standardized, sign, std, render.shape)
        return torch.tensor(loss, dtype=dtype)

    @staticmethod
    def backward(ctx, grad):
        index, weights, standardized, sign, std, shape = ctx.state
        image_grad = np.zeros((math.prod(shape[:-1]), 3), standardized.dtype)
        _backward_kernel(float(grad), index, weights, standardized, sign, std, image_grad)
        return torch.from_numpy(image_grad).reshape(shape), None, None, None


class MaskedPixels:
    """A level's fixed loss weights, gathered: the flat indices ``[P]`` of the pixels with a non-zero
    weight, their weights ``[P]`` and the standardised query there ``[P, 3]``, in the render's dtype."""

    def __init__(self, weights: torch.Tensor, standardized_query: torch.Tensor) -> None:
        flat = weights.detach().reshape(-1)
        self.index = flat.nonzero().squeeze(1).contiguous()
        self.weights = flat.index_select(0, self.index).contiguous()
        self.query = standardized_query.detach().reshape(-1, 3).index_select(0, self.index).contiguous()

    def loss(self, render: torch.Tensor) -> torch.Tensor:
        """The loss of ``render`` ``[h, w, 3]`` (CPU, the dtype of the weights): a 0-d tensor,
        differentiable to ``render``."""
        return StandardizedL1.apply(render, self.index, self.weights, self.query)
