"""The fit's loss and metrics."""

from __future__ import annotations

import math

import kornia
import torch

from lsgsfw.fit.losses import photometric_loss, psnr, ssim


class TestSsim:
    def test_equals_kornia_metrics_ssim(self):
        g = torch.Generator().manual_seed(0)
        a, b = torch.rand(24, 32, 3, generator=g), torch.rand(24, 32, 3, generator=g)
        b = 0.5 * a + 0.5 * b  # correlated, so that the structure term matters
        expected = kornia.metrics.ssim(a.permute(2, 0, 1)[None], b.permute(2, 0, 1)[None], 11, max_val=1.0).mean()
        assert torch.allclose(ssim(a, b), expected, atol=1e-6)

    def test_is_one_for_equal_images_and_differentiable(self):
        a = torch.rand(24, 32, 3, requires_grad=True)
        value = ssim(a, a.detach())
        assert abs(float(value.detach()) - 1.0) < 1e-5
        (1 - ssim(a, torch.rand(24, 32, 3))).backward()
        assert a.grad is not None and bool(torch.isfinite(a.grad).all())


class TestPhotometricLoss:
    def test_weights_l1_and_dssim(self):
        a, b = torch.rand(24, 32, 3), torch.rand(24, 32, 3)
        l1, d_ssim = float((a - b).abs().mean()), 1 - float(ssim(a, b))
        assert math.isclose(float(photometric_loss(a, b, 0.2)), 0.8 * l1 + 0.2 * d_ssim, rel_tol=1e-5)
        assert math.isclose(float(photometric_loss(a, b, 0.0)), l1, rel_tol=1e-6)


class TestPsnr:
    def test_known_value(self):
        a = torch.zeros(4, 4, 3)
        assert math.isclose(psnr(a + 0.1, a), 20.0, rel_tol=1e-5)
        assert psnr(a, a) == math.inf
