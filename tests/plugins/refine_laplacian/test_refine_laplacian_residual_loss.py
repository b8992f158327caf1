"""refiner.residual_loss: the per-pixel loss of the residual (l1, the paper's; log_l1, robust)."""

import pytest
import torch

from lsgsfw.geometry import center_error, rotation_error_deg
from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import plane_refine_case
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner
from lsgsfw_plugins.refine_laplacian.residual_loss import residual_loss, residual_scale


def test_l1_is_the_residual_itself():
    residual = torch.rand(5, 7, dtype=torch.float64)
    assert torch.equal(residual_loss(residual, "l1", 0.1), residual)


def test_log_l1_has_slope_one_at_zero_and_half_at_the_scale():
    residual = torch.tensor([0.0, 0.2, 2.0], dtype=torch.float64, requires_grad=True)
    residual_loss(residual, "log_l1", 0.2).sum().backward()
    assert torch.allclose(residual.grad, torch.tensor([1.0, 0.5, 0.2 / 2.2], dtype=torch.float64))


def test_log_l1_is_below_l1_and_grows_ever_slower():
    residual = torch.linspace(0.01, 5.0, 50, dtype=torch.float64)
    loss = residual_loss(residual, "log_l1", 0.3)
    assert (loss < residual).all() and (loss.diff()[1:] < loss.diff()[:-1]).all()


def test_an_infinite_scale_is_the_plain_l1():
    residual = torch.rand(4, 4, dtype=torch.float64)
    assert torch.equal(residual_loss(residual, "log_l1", float("inf")), residual)


def test_the_scale_is_a_multiple_of_the_median_over_weighted_pixels():
    residual = torch.tensor([[1.0, 2.0, 3.0], [100.0, 100.0, 100.0]])
    weights = torch.tensor([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]) / 3
    assert residual_scale(residual, weights, 2.0) == pytest.approx(4.0)
    assert residual_scale(residual, torch.zeros_like(weights), 2.0) == float("inf")


@pytest.mark.parametrize("field,value", [("residual_loss", "l2"), ("residual_scale", 0.0)])
def test_bad_settings_name_the_key(field, value):
    with pytest.raises(ValueError, match=f"refiner.{field}"):
        LaplacianRefiner(LaplacianRefinerConfig(**{field: value}))


def test_log_l1_converges_like_l1_on_a_clean_query():
    """The robust loss is L1 near the optimum: from the ~1 deg start it reaches the true pose as l1 does,
    and the level records the scale it used."""
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=100, residual_loss="log_l1", residual_scale=1.0, early_stopping=False, mask="alpha_valid",
                                 standardize_window=0)  # global standardisation, as l1's own test
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert float(rotation_error_deg(case.init_cam_from_world, case.gt_cam_from_world)) > 1.0
    assert float(rotation_error_deg(result.cam_from_world, case.gt_cam_from_world)) < 0.02
    assert float(center_error(result.cam_from_world, case.gt_cam_from_world)) < 0.002
    assert all(level["residual_scale"] > 0 for level in result.diagnostics["levels"])
