"""renderer=gsplat (CPU check path) against renderer=torch on the built-in synthetic_uav maps: PSNR >= 40 dB.

The maps hold opaque Gaussians, where gsplat's 0.999 alpha clamp and renderer=torch's 0.99 differ
(conventions.py); images, alpha and the expected depth must still agree to 40 dB.
"""

from __future__ import annotations

import pytest
import torch

from lsgsfw.config import SyntheticUAVConfig
from lsgsfw_plugins.renderer_torch import TorchRenderer
from gsplat_test_support import psnr, requires_gsplat

pytestmark = requires_gsplat

MIN_PSNR_DB = 40.0


def compare_on_map(preset: str, num_views: int, size: tuple[int, int] | None = None) -> list[dict[str, float]]:
    from lsgsfw.data.synthetic_uav.loader import load_synthetic_uav
    from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

    dataset = load_synthetic_uav(SyntheticUAVConfig(preset=preset))
    scene = dataset.load_scene()
    step = max(1, len(dataset.database) // num_views)
    rows = []
    for view in dataset.database[::step][:num_views]:
        camera = view.camera if size is None else view.camera.resized(*size)
        ours = GsplatRenderer({"backend": "torch_reference"}).render(scene, camera, view.cam_from_world)
        theirs = TorchRenderer().render(scene, camera, view.cam_from_world)
        covered = theirs.alpha > 0.5
        depth_scale = theirs.depth[covered].max()  # depth PSNR relative to the view's depth range
        rows.append({
            "rgb": psnr(ours.rgb, theirs.rgb),
            "alpha": psnr(ours.alpha, theirs.alpha),
            "depth": psnr(ours.depth[covered] / depth_scale, theirs.depth[covered] / depth_scale),
            "covered": covered.float().mean().item(),
        })
    return rows


def assert_close(rows):
    for row in rows:
        assert row["covered"] > 0.5, row
        assert min(row["rgb"], row["alpha"], row["depth"]) >= MIN_PSNR_DB, row


@pytest.mark.slow
@pytest.mark.ci  # about 8 s: in the CI subset
def test_tiny_map_matches_renderer_torch():
    assert_close(compare_on_map("tiny", num_views=3))


@pytest.mark.slow
def test_small_map_matches_renderer_torch():
    assert_close(compare_on_map("small", num_views=2, size=(320, 240)))
