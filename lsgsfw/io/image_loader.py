"""Lazy image loading for views: read, check the size, undistort, resize (with K scaled by the caller)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .errors import FormatError
from .images import read_image
from .undistort import Undistorter


@dataclass
class ImageLoader:
    """Callable ``() -> [H, W, 3]`` float32 image for :attr:`lsgsfw.types.View.loader` (picklable).

    Attributes:
        path: the image file.
        expected_size: ``(width, height)`` the file must have (the camera it was registered with).
        undistorter: undistorts the image at ``expected_size`` first (None: pinhole camera).
        output_size: ``(width, height)`` after resizing (None: keep).
    """

    path: Path
    expected_size: tuple[int, int]
    undistorter: Undistorter | None = None
    output_size: tuple[int, int] | None = None

    def __call__(self) -> torch.Tensor:
        image = read_image(self.path)  # names the file when missing or unreadable
        size = (int(image.shape[1]), int(image.shape[0]))
        if size != tuple(self.expected_size):
            raise FormatError(
                self.path, f"image is {size[0]}x{size[1]} but its camera is {self.expected_size[0]}x{self.expected_size[1]}"
            )
        if self.undistorter is not None:
            image = self.undistorter.undistort_image(image)
        if self.output_size is not None and tuple(self.output_size) != size:
            image = resize_image(image, self.output_size)
        return image


def resize_image(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``[H, W, 3]`` -> ``[h, w, 3]`` for ``size = (w, h)``; area averaging when shrinking."""
    import cv2

    width, height = int(size[0]), int(size[1])
    shrinking = width < image.shape[1] or height < image.shape[0]
    out = cv2.resize(image.numpy(), (width, height), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
    return torch.from_numpy(np.ascontiguousarray(out.reshape(height, width, -1)))


def fit_long_side(width: int, height: int, max_size: int) -> tuple[int, int]:
    """Size with the long side at most ``max_size`` (aspect kept, never enlarged; 0 keeps the size)."""
    long_side = max(width, height)
    if max_size <= 0 or long_side <= max_size:
        return width, height
    scale = max_size / long_side
    return max(1, round(width * scale)), max(1, round(height * scale))


__all__ = ["ImageLoader", "resize_image", "fit_long_side"]
