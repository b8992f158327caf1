"""The small interface between the retriever and its dense local-feature extractors."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch
import torch.nn.functional as F

from lsgsfw.plugin.variants import Variants

from .config import DenseSiftBackboneConfig, DinoV2BackboneConfig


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


def _dense_sift(cfg: Any, image_size: int) -> DenseBackbone:
    from .dense_sift import DenseSiftBackbone

    return DenseSiftBackbone(image_size=image_size, bin_sizes=list(cfg.bin_sizes), stride=cfg.stride, min_contrast=cfg.min_contrast)


def _dinov2(cfg: Any, image_size: int) -> DenseBackbone:
    from .dinov2_backbone import DinoV2Backbone

    return DinoV2Backbone(model=cfg.model, checkpoint=cfg.checkpoint, layer=cfg.layer, facet=cfg.facet, image_size=image_size, device=cfg.device)


#: the backbones by name (``retriever/backbone=<name>``); a new one is a module and one ``BACKBONES.add``
BACKBONES: Variants[DenseBackbone] = Variants("retriever.backbone")
BACKBONES.add(DenseSiftBackboneConfig, _dense_sift)
BACKBONES.add(DinoV2BackboneConfig, _dinov2)


def make_backbone(cfg: Any) -> DenseBackbone:
    """The backbone selected by the retriever config's ``backbone`` (a name or its node)."""
    return BACKBONES.build(cfg.backbone, cfg.image_size)
