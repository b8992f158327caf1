"""The small interface between the retriever and its dense local-feature extractors."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch
import torch.nn.functional as F


class DenseBackbone(ABC):
    """Turns an image into a set of L2-normalised local descriptors."""

    #: descriptor size D
    dim: int

    @abstractmethod
    def describe(self, image: torch.Tensor) -> torch.Tensor:
        """``[N, D]`` unit-norm local descriptors of ``image`` ``[H, W, 3]`` float32 in [0, 1]."""

    @abstractmethod
    def settings(self) -> dict[str, Any]:
        """Every setting that changes the descriptors (JSON-serialisable; keys the disk cache)."""


def resize_long_side(image: torch.Tensor, long_side: int) -> torch.Tensor:
    """``[H, W, 3]`` -> ``[1, 3, h, w]`` with ``max(h, w) == long_side`` (0 keeps the size).

    Downscaling is antialiased so that descriptors of a large photo and of a small render of the
    same view agree.
    """
    if image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"image must be [H, W, 3], got {tuple(image.shape)}")
    chw = image.permute(2, 0, 1)[None].float()  # [1, 3, H, W]
    height, width = image.shape[:2]
    if long_side <= 0 or max(height, width) == long_side:
        return chw
    scale = long_side / max(height, width)
    size = (max(1, round(height * scale)), max(1, round(width * scale)))
    return F.interpolate(chw, size=size, mode="bilinear", align_corners=False, antialias=scale < 1)


def make_backbone(cfg: Any) -> DenseBackbone:
    """The backbone named by ``cfg.backbone`` (``dense_sift`` or ``dinov2``)."""
    if cfg.backbone == "dense_sift":
        from .dense_sift import DenseSiftBackbone

        return DenseSiftBackbone(
            image_size=cfg.image_size,
            bin_sizes=list(cfg.sift_bin_sizes),
            stride=cfg.sift_stride,
            min_contrast=cfg.sift_min_contrast,
        )
    if cfg.backbone == "dinov2":
        from .dinov2_backbone import DinoV2Backbone

        return DinoV2Backbone(
            model=cfg.dinov2_model,
            checkpoint=cfg.dinov2_checkpoint,
            layer=cfg.dinov2_layer,
            facet=cfg.dinov2_facet,
            image_size=cfg.image_size,
            device=cfg.device,
        )
    raise ValueError(f"unknown retriever.backbone {cfg.backbone!r}; choose dense_sift or dinov2")
