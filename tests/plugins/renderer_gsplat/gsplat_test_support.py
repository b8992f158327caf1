"""Shared pieces of the renderer_gsplat tests: the skip when gsplat is missing, PSNR, the hard scenes."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import torch



def _gsplat_missing() -> bool:
    try:
        return importlib.util.find_spec("gsplat") is None
    except ValueError:  # sys.modules["gsplat"] is None: its import is blocked
        return True


GSPLAT_MISSING = _gsplat_missing()
#: module-level mark of every test that needs gsplat (its PyTorch reference functions or its kernels)
requires_gsplat = pytest.mark.skipif(
    GSPLAT_MISSING, reason="gsplat is not installed (optional extra: pip install -e '.[gsplat]')"
)
requires_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device: gsplat's kernels are not run here")

# the hard scenes of the renderer_torch tests (behind the camera, near plane, off screen, thin,
# zero opacity, early stop, saturated opacity): the same scenes check both renderers
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "renderer_torch"))
from renderer_torch_scenes import edge_case_camera, edge_case_scene, saturated_edge_case_scene  # noqa: E402


def psnr(a: torch.Tensor, b: torch.Tensor) -> float:
    """PSNR in dB of two images in [0, 1] (inf when equal)."""
    mse = ((a.double() - b.double()) ** 2).mean().item()
    return float("inf") if mse == 0 else -10.0 * torch.log10(torch.tensor(mse)).item()


__all__ = ["edge_case_camera", "edge_case_scene", "psnr", "requires_cuda", "requires_gsplat", "saturated_edge_case_scene"]
