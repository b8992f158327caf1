"""A RelPose baseline: the query is assumed to look like the reference (identity rotation)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lsgsfw.interfaces import RelPose
from lsgsfw.types import Camera, RelPoseEstimate


def _gray_small(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``[h, w]`` grayscale of ``image`` ``[H, W, 3]`` resized to ``size = (h, w)``."""
    gray = image.float().mean(-1)[None, None]
    return F.interpolate(gray, size=size, mode="area")[0, 0]


class ReferenceRotationRelPose(RelPose):
    """Identity ``query_from_ref``; centre pixel to centre pixel; confidence = image NCC in [0, 1]."""

    def __init__(self, downscale: int = 4) -> None:
        self.downscale = max(1, int(downscale))

    def estimate(self, query: torch.Tensor, query_camera: Camera, reference: torch.Tensor, reference_camera: Camera) -> RelPoseEstimate:
        size = (max(1, query.shape[0] // self.downscale), max(1, query.shape[1] // self.downscale))
        a = _gray_small(query, size)
        b = _gray_small(reference, size)
        a = a - a.mean()
        b = b - b.mean()
        denom = (a.norm() * b.norm()).item()
        # A textureless image has no correlation to speak of: confidence 0.
        ncc = float((a * b).sum() / denom) if denom > 1e-8 else 0.0
        return RelPoseEstimate(
            query_from_ref=torch.eye(4, dtype=torch.float64),
            query_pixel=torch.tensor([query_camera.cx, query_camera.cy], dtype=torch.float64),
            ref_pixel=torch.tensor([reference_camera.cx, reference_camera.cy], dtype=torch.float64),
            confidence=max(0.0, ncc),
            diagnostics={"ncc": ncc},
        )
