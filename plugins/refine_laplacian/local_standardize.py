"""Images standardised per neighbourhood (``refiner.standardize_window`` > 0).

The global standardisation (``refiner.standardize``) undoes one affine colour change per channel. A
query on another day (gamma, white balance), a map's regional colour errors and haze change the
colours by different amounts in different parts of the image: standardised per ``window`` x
``window`` neighbourhood, each part is compared with its own gain and offset.

The neighbourhood sums are running sums in a numba loop (torch's CPU ``avg_pool2d`` took ~13 ms per 7
x 240 x 320 pass with a 9-tap kernel, ``cumsum`` and its flipped backward ~4 ms); a box sum with
zeros beyond the image is its own adjoint, so the backward pass is the same loop.
:class:`LocalStandardizedL1` is a pyramid level's whole loss (standardisation and weighted L1) in
numba loops with the backward written out, which the refiner uses on the CPU.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit, prange


@njit(cache=True, parallel=True)
def _box_sum_kernel(values, reach, out):
    """``out [c, h, w]``: the sums of ``values [c, h, w]`` over each ``(2 reach + 1)``-square within the
    image; running sums in float64 along the rows, then along the columns. A channel's values are all
    read (into the row sums) before its output is written, so ``out`` may be ``values``."""
    channels, height, width = values.shape
    rows = np.empty((channels, height, width), np.float64)
    for ch in prange(channels):
        for y in range(height):
            running = 0.0
            for x in range(min(reach, width)):
                running += values[ch, y, x]
            for x in range(width):
                if x + reach < width:
                    running += values[ch, y, x + reach]
                if x - reach - 1 >= 0:
                    running -= values[ch, y, x - reach - 1]
                rows[ch, y, x] = running
        column = np.zeros(width, np.float64)
        for y in range(min(reach, height)):
            column += rows[ch, y]
        for y in range(height):
            if y + reach < height:
                column += rows[ch, y + reach]
            if y - reach - 1 >= 0:
                column -= rows[ch, y - reach - 1]
            for x in range(width):
                out[ch, y, x] = column[x]


def _box_sum_array(values: torch.Tensor, window: int) -> torch.Tensor:
    array = values.detach().contiguous().numpy()
    out = np.empty_like(array)
    _box_sum_kernel(array, window // 2, out)
    return torch.from_numpy(out)


class _BoxSum(torch.autograd.Function):
    @staticmethod
    def forward(ctx, values: torch.Tensor, window: int) -> torch.Tensor:
        ctx.window = window
        return _box_sum_array(values, window)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        return _box_sum_array(grad, ctx.window), None  # the box sum is symmetric: its own adjoint


def box_sum(values: torch.Tensor, window: int) -> torch.Tensor:
    """The sum of ``values`` ``[c, h, w]`` over each ``window`` x ``window`` neighbourhood within the
    image (zeros beyond it), ``[c, h, w]``; differentiable; on other devices than the CPU :func:`box_sum_torch`."""
    return _BoxSum.apply(values, window) if values.device.type == "cpu" else box_sum_torch(values, window)


def box_sum_torch(values: torch.Tensor, window: int) -> torch.Tensor:
    """:func:`box_sum` as two running sums in torch (any device)."""
    reach = window // 2
    padded = torch.nn.functional.pad(values, (reach + 1, reach, reach + 1, reach))  # one more zero in front: running[0] = 0
    running = padded.cumsum(-1)
    running = (running[..., window:] - running[..., :-window]).cumsum(-2)
    return running[..., window:, :] - running[..., :-window, :]


class LocalStandardizer:
    """Images standardised per ``window`` x ``window`` neighbourhood of the pixels with a weight
    (``weights`` ``[h, w]``, fixed for a pyramid level, so their counts are summed once): minus the
    neighbourhood's mean, over its std, the std at least ``floor`` x the image's std over those
    pixels (per channel), so that flat neighbourhoods are not amplified noise. Relative, so an image
    k times as bright is standardised alike (an absolute floor would cut a dark query's
    neighbourhoods and not the render's)."""

    def __init__(self, weights: torch.Tensor, window: int, floor: float) -> None:
        self.kept = (weights > 0).to(weights.dtype)  # [h, w]
        self.count = self.kept.sum().clamp_min(1.0)
        self.share = box_sum(self.kept[None], window).clamp_min(1e-6)  # [1, h, w]: the kept pixels per neighbourhood
        self.window, self.floor = window, floor

    def __call__(self, image: torch.Tensor) -> torch.Tensor:
        """``image`` ``[h, w, 3]`` standardised, ``[h, w, 3]``."""
        kept = self.kept.to(image.dtype)
        x = image.permute(2, 0, 1)  # [3, h, w]
        x = x - (x * kept).sum((1, 2), keepdim=True) / self.count  # about the global mean: the sums cancel less
        kept_x = x * kept
        global_var = (kept_x * x).sum((1, 2), keepdim=True) / self.count
        boxed = box_sum(torch.cat([kept_x, kept_x * x]), self.window) / self.share.to(image.dtype)  # [6, h, w]
        mean, mean_sq = boxed[:3], boxed[3:]
        var = (mean_sq - mean * mean).clamp_min(0.0)
        # 1e-12: a flat image's sqrt stays differentiable
        return ((x - mean) / (var + self.floor * self.floor * global_var + 1e-12).sqrt()).permute(1, 2, 0)


def standardize_locally(image: torch.Tensor, weights: torch.Tensor, window: int, floor: float = 0.3) -> torch.Tensor:
    """``image`` ``[h, w, 3]`` standardised per neighbourhood (:class:`LocalStandardizer`)."""
    return LocalStandardizer(weights, window, floor)(image)


# ---------------------------------------------------------------- the level's loss in compiled loops
# Channel-major loops over contiguous rows without branches (selects), so that they run on SIMD lanes;
# "reassoc" lets the sums vectorize, no flag drops NaN or inf (they propagate: the refiner stops on them).
FASTMATH = {"contract", "reassoc", "arcp"}


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _local_forward_kernel(render, kept, share, count, weights, query, window, floor_sq, state, boxed):
    """Loss of ``render [h, w, 3]`` against the standardised ``query [3, h, w]`` with ``weights [h, w]``
    (sum 1); ``kept``, ``share [h, w]`` as in :class:`LocalStandardizer`. Writes, for the backward,
    ``state [6, 3, h, w]`` (float64): y (the image about its kept mean), the neighbourhood mean, the
    std, the standardised image, the sign of its difference to the query and 1 where the
    neighbourhood's variance is positive (else 0: clamped). ``boxed [6, h, w]``: scratch."""
    height, width = kept.shape
    y, mean, std, out, sign, positive = state[0], state[1], state[2], state[3], state[4], state[5]
    global_floor = np.empty(3)
    for c in range(3):  # y about the kept mean; boxed: k y and k y^2, summed per neighbourhood below
        total = 0.0
        for i in range(height):
            for j in range(width):
                value = float(render[i, j, c])
                y[c, i, j] = value
                total += kept[i, j] * value
        centre = total / count
        squares = 0.0
        for i in range(height):
            for j in range(width):
                value = y[c, i, j] - centre
                y[c, i, j] = value
                boxed[c, i, j] = kept[i, j] * value
                boxed[3 + c, i, j] = kept[i, j] * value * value
                squares += kept[i, j] * value * value
        global_floor[c] = floor_sq * squares / count + 1e-12
    _box_sum_kernel(boxed, window // 2, boxed)
    loss = 0.0
    for c in range(3):
        for i in range(height):
            for j in range(width):
                inverse_share = 1.0 / share[i, j]
                m = boxed[c, i, j] * inverse_share
                v = boxed[3 + c, i, j] * inverse_share - m * m
                s = math.sqrt(max(v, 0.0) + global_floor[c])
                x = (y[c, i, j] - m) / s
                mean[c, i, j], std[c, i, j], out[c, i, j] = m, s, x
                d = x - query[c, i, j]
                sign[c, i, j] = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)
                positive[c, i, j] = 1.0 if v > 0 else 0.0
                loss += weights[i, j] * abs(d)
    return loss / 3.0


@njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def _local_backward_kernel(grad, kept, share, count, weights, window, floor_sq, state, boxed, image_grad):
    """``image_grad [h, w, 3]``: ``dL/d render`` for the incoming gradient ``grad`` of the loss (the
    formula in :class:`_LocalStandardizedL1`)."""
    height, width = kept.shape
    y, mean, std, out, sign, positive = state[0], state[1], state[2], state[3], state[4], state[5]
    scale = grad / 3.0
    through_global = np.zeros(3)
    for c in range(3):  # boxed: what reaches the neighbourhood sums of k y and k y^2; image_grad: the direct path
        for i in range(height):
            for j in range(width):
                g = weights[i, j] * scale * sign[c, i, j]
                inverse_std = 1.0 / std[c, i, j]
                d_var = -0.5 * g * out[c, i, j] * inverse_std * inverse_std  # dL / d(s^2)
                through_global[c] += d_var
                d_var_kept = d_var * positive[c, i, j]  # through the neighbourhood's variance, where not clamped
                inverse_share = 1.0 / share[i, j]
                boxed[c, i, j] = (-g * inverse_std - 2.0 * mean[c, i, j] * d_var_kept) * inverse_share
                boxed[3 + c, i, j] = d_var_kept * inverse_share
                image_grad[i, j, c] = g * inverse_std
    _box_sum_kernel(boxed, window // 2, boxed)
    for c in range(3):
        d_global = 2.0 * floor_sq * through_global[c] / count
        total = 0.0
        for i in range(height):
            for j in range(width):
                value = image_grad[i, j, c] + kept[i, j] * (boxed[c, i, j] + y[c, i, j] * (2.0 * boxed[3 + c, i, j] + d_global))
                image_grad[i, j, c] = value
                total += value
        shift = total / count  # the centring moves every pixel by the kept mean
        for i in range(height):
            for j in range(width):
                image_grad[i, j, c] -= kept[i, j] * shift


class _LocalStandardizedL1(torch.autograd.Function):
    """``(render [h, w, 3], loss)`` -> the weighted channel-mean L1 between the render standardised as
    :class:`LocalStandardizer` does and the standardised query. Per channel, with k the kept
    pixels, n their count per neighbourhood, N in all, B the box sum, y the render about its kept
    mean: m = B(k y) / n, v = max(B(k y^2) / n - m^2, 0), G = sum(k y^2) / N, s = sqrt(v + f^2 G),
    out = (y - m) / s. Backward, with g = w sign(out - q) / 3 times the incoming gradient and
    q = -g out / (2 s^2) (dL / ds^2), q' = q where v > 0: dL/dy = g / s + k B((-g / s - 2 m q') / n)
    + 2 k y B(q' / n) + 2 f^2 sum(q) k y / N; the centring then subtracts k / N times its image sum."""

    @staticmethod
    def forward(ctx, render: torch.Tensor, loss: "LocalStandardizedL1") -> torch.Tensor:
        values = render.detach().contiguous().numpy()
        loss.generation += 1  # the buffers hold this forward's state until the next one
        value = _local_forward_kernel(values, loss.kept, loss.share, loss.count, loss.weights, loss.query, loss.window,
                                      loss.floor_sq, loss.state, loss.boxed)
        ctx.loss, ctx.generation, ctx.dtype = loss, loss.generation, values.dtype
        return torch.tensor(value, dtype=render.dtype)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        loss = ctx.loss
        if ctx.generation != loss.generation:
            raise RuntimeError("LocalStandardizedL1: backward of an older forward (one backward per loss(), before the next)")
        _local_backward_kernel(float(grad), loss.kept, loss.share, loss.count, loss.weights, loss.window, loss.floor_sq,
                               loss.state, loss.boxed, loss.image_grad)
        return torch.from_numpy(loss.image_grad.astype(ctx.dtype)), None


class LocalStandardizedL1:
    """A pyramid level's loss with neighbourhood standardisation, in compiled loops: the weighted
    (``weights`` ``[h, w]``, sum 1, fixed for the level) channel-mean L1 between the render
    standardised per ``window`` x ``window`` neighbourhood (:class:`LocalStandardizer`) and
    ``standardized_query`` ``[h, w, 3]``; the same value and gradient as the tensor version (the
    tests hold the two together) in less time (7 against 17-24 ms forward+backward at 320 x 240, one
    thread; README, the refiner's compiled losses). CPU tensors."""

    def __init__(self, weights: torch.Tensor, standardized_query: torch.Tensor, window: int, floor: float) -> None:
        weights = weights.detach().double()
        counts = LocalStandardizer(weights, window, floor)  # the kept pixels and their counts, as the tensor version's
        self.weights = weights.contiguous().numpy()
        self.kept, self.share = counts.kept.numpy(), counts.share[0].contiguous().numpy()
        self.count = float(counts.count)
        self.query = standardized_query.detach().double().permute(2, 0, 1).contiguous().numpy()  # [3, h, w]
        self.window, self.floor_sq = window, floor * floor
        height, width = self.kept.shape
        # buffers reused by every iteration (fresh ones cost page faults): the forward's state, scratch, the gradient
        self.state, self.boxed = np.empty((6, 3, height, width)), np.empty((6, height, width))
        self.image_grad = np.empty((height, width, 3))
        self.generation = 0

    def loss(self, render: torch.Tensor) -> torch.Tensor:
        """The loss of ``render`` ``[h, w, 3]``: a 0-d tensor, differentiable to ``render`` (its backward
        before the next call: the two share this object's buffers)."""
        return _LocalStandardizedL1.apply(render, self)
