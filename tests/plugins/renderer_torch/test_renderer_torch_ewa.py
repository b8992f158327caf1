"""The hand-written backward of the EWA projection against autograd through the same formulas."""

from __future__ import annotations

import pytest
import torch

from lsgsfw.geometry import look_at
from lsgsfw_plugins.renderer_torch.ewa import ProjectRows, projection_reference
from lsgsfw_plugins.renderer_torch.projection import Intrinsics

INTR = Intrinsics(fx=40.0, fy=35.0, cx=22.0, cy=14.0, width=41, height=31)


def random_rows(seed: int, num: int = 64):
    """Rows in front of, beside (beyond the x/z, y/z clamp), at and behind the camera, two poses."""
    g = torch.Generator().manual_seed(seed)
    dt = torch.float64
    means = torch.randn(num, 3, generator=g, dtype=dt) * torch.tensor([3.0, 2.0, 1.0], dtype=dt)
    means[-4:] = torch.tensor([0.0, -7.0, 1.0], dtype=dt) + 0.1 * torch.randn(4, 3, generator=g, dtype=dt)  # behind both cameras
    quats = torch.randn(num, 4, generator=g, dtype=dt)
    scales = torch.exp(torch.randn(num, 3, generator=g, dtype=dt) - 2.0)
    opacities = 0.05 + 0.95 * torch.rand(num, generator=g, dtype=dt)
    poses = torch.stack([look_at(torch.tensor([0.0, -5.0, 1.0]), torch.zeros(3)),
                         look_at(torch.tensor([1.0, -4.0, 2.0]), torch.tensor([0.2, 0.0, 0.1]))]).to(dt)
    pose_index = torch.arange(num) % 2
    return means, quats, scales, opacities, poses[pose_index, :3, :3].contiguous(), poses[pose_index, :3, 3].contiguous()


def attribute_major(means, quats, scales, opacities, rotations, translations):
    """The layout ProjectRows takes: one contiguous row per component."""
    rows = [t.reshape(t.shape[0], -1).t().contiguous() for t in (means, quats, scales, rotations, translations)]
    return rows[0], rows[1], rows[2], opacities, rows[3], rows[4]


@pytest.mark.parametrize("antialiased", [False, True], ids=["classic", "antialiased"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_project_rows_matches_autograd(seed, antialiased):
    inputs = [x.clone().requires_grad_(True) for x in attribute_major(*random_rows(seed))]
    constants = ((INTR.fx, INTR.fy, INTR.cx, INTR.cy), INTR.limits, 0.01, 1e10, 0.3, antialiased)
    fast = ProjectRows.apply(*inputs, *constants)
    ok = fast[5]
    assert 0 < int(ok.sum()) < len(ok)  # some rows behind the camera
    ref_inputs = [x.detach().clone().requires_grad_(True) for x in inputs]
    ref = projection_reference(*ref_inputs, *constants)
    g = torch.Generator().manual_seed(seed + 10)
    weights = [torch.randn(t.shape, generator=g, dtype=t.dtype) * ok for t in ref]
    for got, want in zip(fast[:4], ref):
        assert got.shape == want.shape
        assert torch.allclose(got[..., ok], want[..., ok], rtol=1e-10, atol=1e-10)
    sum(((t * w).sum() for t, w in zip(fast[:4], weights))).backward()
    sum(((t * w).sum() for t, w in zip(ref, weights))).backward()
    for name, got, want in zip(["means", "quats", "scales", "opacities", "rotations", "translations"], inputs, ref_inputs):
        assert torch.allclose(got.grad, want.grad, rtol=1e-8, atol=1e-9), name


def test_project_rows_covers_the_clamp_of_x_over_z():
    means, *_ = random_rows(0)
    _, _, _, _, rotations, translations = random_rows(0)
    p = (rotations @ means[:, :, None])[..., 0] + translations
    x_over_z = p[:, 0] / p[:, 2]
    lx_max, lx_min, _, _ = INTR.limits
    in_front = p[:, 2] > 0.01
    assert bool(((x_over_z > lx_max) | (x_over_z < lx_min))[in_front].any())  # the test above reaches the clamp
