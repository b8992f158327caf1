"""The fitted map on disk: Inria layout (f_rest channel-major, activations inverted), read back by read_ply."""

from __future__ import annotations

import numpy as np
import plyfile
import torch

from lsgsfw.fit.params import GaussianParameters
from lsgsfw.io.ply import read_ply, write_ply


def trained_like_params(n: int = 50, degree: int = 3) -> GaussianParameters:
    g = torch.Generator().manual_seed(4)
    k = (degree + 1) ** 2
    return GaussianParameters.from_tensors(
        means=torch.randn(n, 3, generator=g), log_scales=torch.randn(n, 3, generator=g) - 3, quats=torch.randn(n, 4, generator=g),
        opacity_logits=torch.randn(n, generator=g) * 3, sh_dc=torch.randn(n, 1, 3, generator=g), sh_rest=torch.randn(n, k - 1, 3, generator=g))


class TestFittedMapPly:
    def test_round_trip_through_read_ply(self, tmp_path):
        params = trained_like_params()
        scene = params.detached_scene()
        write_ply(tmp_path / "map.ply", scene)
        back = read_ply(tmp_path / "map.ply")
        for name in ("means", "quats", "scales", "opacities", "sh"):
            assert torch.allclose(getattr(back, name), getattr(scene, name), rtol=1e-5, atol=1e-6), name

    def test_inria_columns_hold_the_raw_values(self, tmp_path):
        params = trained_like_params(n=5)
        write_ply(tmp_path / "map.ply", params.detached_scene())
        vertex = plyfile.PlyData.read(str(tmp_path / "map.ply"))["vertex"].data
        rest = params.sh_rest.detach().numpy()  # [N, 15, 3]
        for c in range(3):
            for k in range(15):  # f_rest[c * 15 + k] is coefficient k + 1 of channel c (channel-major)
                np.testing.assert_allclose(vertex[f"f_rest_{c * 15 + k}"], rest[:, k, c], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(vertex["opacity"], params.opacity_logits.detach().numpy(), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(vertex["scale_0"], params.log_scales.detach().numpy()[:, 0], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(vertex["f_dc_2"], params.sh_dc.detach().numpy()[:, 0, 2], rtol=1e-6)
        quats = params.quats.detach()
        np.testing.assert_allclose(vertex["rot_1"], (quats / quats.norm(dim=-1, keepdim=True)).numpy()[:, 1], rtol=1e-5, atol=1e-6)
