"""refiner.standardize_window: query and render standardised per neighbourhood (standardize_locally)."""

import math

import pytest
import torch

from lsgsfw.geometry import center_error, rotation_error_deg
from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import plane_refine_case
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.local_standardize import LocalStandardizedL1, box_sum, box_sum_torch, standardize_locally
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner


def test_an_affine_colour_change_does_not_change_the_result():
    image = torch.rand(20, 24, 3, dtype=torch.float64)
    weights = torch.ones(20, 24, dtype=torch.float64)
    changed = 0.6 * image + torch.tensor([0.1, 0.2, -0.05], dtype=torch.float64)
    for floor in (0.0, 0.3, 2.0):  # the floor is relative to the image's own std: it keeps the invariance
        assert torch.allclose(standardize_locally(changed, weights, 7, floor), standardize_locally(image, weights, 7, floor), atol=1e-8)


def test_the_running_sums_give_the_box_sums():
    values = torch.rand(3, 17, 23, dtype=torch.float64)
    for window in (1, 5, 9, 41):
        reach = window // 2
        direct = torch.stack([torch.stack([values[:, max(0, i - reach): i + reach + 1, max(0, j - reach): j + reach + 1].sum((1, 2))
                                           for j in range(23)], -1) for i in range(17)], -2)
        assert torch.allclose(box_sum(values, window), direct, atol=1e-12)


def test_the_box_sums_gradient_is_the_box_sum_and_the_torch_path_agrees():
    values = torch.rand(2, 9, 11, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda v: box_sum(v, 5), (values,))
    assert torch.allclose(box_sum_torch(values, 5), box_sum(values, 5))


def test_the_floor_keeps_a_faint_neighbourhood_faint():
    """A faint ripple beside strong texture: without a floor it is stretched to unit contrast, with the
    default floor it stays below the strong texture's."""
    torch.manual_seed(0)
    image = torch.full((16, 32, 3), 0.5, dtype=torch.float64)
    image[:, :16] += 0.3 * torch.rand(16, 16, 1, dtype=torch.float64)
    image[:, 16:] += 0.003 * torch.rand(16, 16, 1, dtype=torch.float64)
    weights = torch.ones(16, 32, dtype=torch.float64)
    stretched, floored = standardize_locally(image, weights, 5, 0.0), standardize_locally(image, weights, 5)
    assert stretched[2:-2, 20:-2].std() > 0.5 and floored[2:-2, 20:-2].std() < 0.1 * floored[2:-2, 2:12].std()


def test_a_flat_image_gives_zeros_not_noise():
    out = standardize_locally(torch.full((10, 12, 3), 0.4), torch.ones(10, 12), 5)
    assert torch.isfinite(out).all() and out.abs().max() < 1e-5


def test_pixels_without_weight_do_not_enter_the_neighbourhood_statistics():
    image = torch.rand(16, 16, 3, dtype=torch.float64)
    weights = torch.ones(16, 16, dtype=torch.float64)
    weights[:, :4] = 0.0
    garbage = image.clone()
    garbage[:, :4] = 5.0
    a, b = standardize_locally(image, weights, 5), standardize_locally(garbage, weights, 5)
    assert torch.allclose(a[:, 4:], b[:, 4:]) and not torch.allclose(a[:, :4], b[:, :4])


def test_local_standardisation_copes_with_a_colour_ramp_that_global_does_not():
    """A query whose brightness ramps across the image (vignetting, haze): from the ~1 deg start the
    global standardisation walks away (measured 3.5 deg), the local one ends within 0.4 deg (measured)."""
    case = plane_refine_case()
    ramp = torch.linspace(0.7, 1.1, case.query.shape[1])[None, :, None]
    query = (case.query * ramp).clamp(0, 1)
    errors = {}
    for window in (0, 9):
        cfg = LaplacianRefinerConfig(iterations=100, standardize_window=window, early_stopping=False, mask="alpha_valid")
        result = LaplacianRefiner(cfg).refine(query, case.camera, case.init_cam_from_world, None, MockRenderer())
        errors[window] = float(rotation_error_deg(result.cam_from_world, case.gt_cam_from_world)), float(center_error(result.cam_from_world, case.gt_cam_from_world))
    assert errors[9][0] < 0.5 and errors[9][0] < 0.25 * errors[0][0] and errors[9][1] < 0.25 * errors[0][1]


@pytest.mark.parametrize("window", [-1, 8])
def test_the_window_is_zero_or_odd(window):
    with pytest.raises(ValueError, match="refiner.standardize_window"):
        LaplacianRefiner(LaplacianRefinerConfig(standardize_window=window))


@pytest.mark.parametrize("levels, expected", [("all", [9, 9]), ("finest", [None, 9])])
def test_the_levels_that_standardise_locally(levels, expected):
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=20, pyramid_levels=2, standardize_window=9, standardize_window_levels=levels, mask="alpha_valid")
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert [level.get("standardize_window") for level in result.diagnostics["levels"]] == expected


def test_the_window_levels_are_named():
    with pytest.raises(ValueError, match="standardize_window_levels"):
        LaplacianRefiner(LaplacianRefinerConfig(standardize_window=9, standardize_window_levels="coarse"))


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_the_compiled_loss_is_the_tensor_loss_in_value_and_gradient(dtype):
    torch.manual_seed(1)
    weights = torch.rand(23, 31, dtype=dtype) * (torch.rand(23, 31) > 0.3)
    weights = weights / weights.sum()
    query = standardize_locally(torch.rand(23, 31, 3, dtype=dtype), weights, 5)
    render = torch.rand(23, 31, 3, dtype=dtype, requires_grad=True)
    tensor_loss = ((standardize_locally(render, weights, 5) - query).abs().mean(-1) * weights).sum()
    compiled_loss = LocalStandardizedL1(weights, query, 5, 0.3).loss(render)
    (tensor_grad,), (compiled_grad,) = torch.autograd.grad(tensor_loss, render), torch.autograd.grad(compiled_loss, render)
    tolerance = 1e-12 if dtype == torch.float64 else 1e-5
    assert compiled_loss.dtype == dtype and float(compiled_loss.detach()) == pytest.approx(float(tensor_loss.detach()), rel=tolerance)
    assert torch.allclose(compiled_grad, tensor_grad, atol=tolerance * float(tensor_grad.abs().max()))


def test_the_compiled_loss_lets_a_nan_through_and_refuses_a_stale_backward():
    weights = torch.full((8, 9), 1 / 72, dtype=torch.float64)
    loss = LocalStandardizedL1(weights, torch.zeros(8, 9, 3, dtype=torch.float64), 3, 0.3)
    broken = torch.rand(8, 9, 3, dtype=torch.float64)
    broken[2, 3, 1] = float("nan")
    assert math.isnan(float(loss.loss(broken)))  # the refiner stops on it
    render = torch.rand(8, 9, 3, dtype=torch.float64, requires_grad=True)
    first = loss.loss(render)
    loss.loss(render)
    with pytest.raises(RuntimeError, match="older forward"):
        first.backward()
