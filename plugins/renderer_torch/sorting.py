"""Sorting on the CPU hot path: numpy's vectorized sorts where torch's are several times slower."""

from __future__ import annotations

import numpy as np
import torch


def argsort_distinct(keys: torch.Tensor) -> torch.Tensor:
    """``[n]`` long permutation that sorts the distinct integer ``keys`` ``[n]`` ascending.

    On CPU through numpy, whose vectorized quicksort is about 5x faster than ``torch.argsort``
    for the 10^4-10^6 keys of a render; the keys are distinct, so every sort gives the same order.
    """
    if keys.device.type == "cpu":
        return torch.from_numpy(np.argsort(keys.numpy()))
    return torch.argsort(keys)


def sort_distinct(values: torch.Tensor) -> torch.Tensor:
    """``values [n]`` (distinct integers) sorted ascending; numpy's sort on CPU, as :func:`argsort_distinct`."""
    if values.device.type == "cpu":
        return torch.from_numpy(np.sort(values.numpy()))
    return torch.sort(values).values


def stable_argsort_small(values: torch.Tensor, bound: int) -> torch.Tensor:
    """``[n]`` long stable ascending order of the non-negative integers ``values [n]`` (any dtype
    holding them exactly), all below ``bound``. Below 2^15 on CPU: numpy's radix sort of 16-bit
    integers (linear time, ~10x ``torch.argsort`` for 10^5 values); else a sort of the distinct
    keys ``value * n + position``."""
    n = values.shape[0]
    if values.device.type == "cpu" and bound <= 2**15:
        return torch.from_numpy(np.argsort(values.to(torch.int16).numpy(), kind="stable").astype(np.int64))
    return argsort_distinct(values.to(torch.int64) * n + torch.arange(n, device=values.device))


def depth_order(depths: torch.Tensor) -> torch.Tensor:
    """``[M]`` the stable ascending order of the positive ``depths`` ``[M]`` (ties keep index order)."""
    m = depths.shape[0]
    if depths.dtype == torch.float32 and m < 2**32:
        # the bit patterns of positive floats order like their values; the index breaks ties
        bits = depths.view(torch.int32).to(torch.int64)
        return argsort_distinct(bits.bitwise_left_shift_(32).add_(torch.arange(m, device=depths.device)))
    return torch.argsort(depths, stable=True)
