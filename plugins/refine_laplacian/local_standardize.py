"""Images standardised per neighbourhood (``refiner.standardize_window`` > 0).

The global standardisation (``refiner.standardize``) undoes one affine colour change per channel. A
query on another day (gamma, white balance), a map's regional colour errors and haze change the
colours by different amounts in different parts of the image: standardised per ``window`` x
``window`` neighbourhood, each part is compared with its own gain and offset.

The neighbourhood sums are running sums in a numba loop (torch's CPU ``avg_pool2d`` took ~13 ms per 7
x 240 x 320 pass with a 9-tap kernel, ``cumsum`` and its flipped backward ~4 ms); a box sum with
zeros beyond the image is its own adjoint, so the backward pass is the same loop.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit, prange


@njit(cache=True, parallel=True)
def _box_sum_kernel(values, reach, out):
    """``out [c, h, w]``: the sums of ``values [c, h, w]`` over each ``(2 reach + 1)``-square within the
    image; running sums in float64 along the rows, then along the columns."""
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
