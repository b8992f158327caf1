"""The compiled loss (standardized_l1.py) against its reference twin: refiner.standardize and the
weighted channel-mean L1 written with tensor operations, value and gradient."""

import dataclasses

import pytest
import torch

from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import plane_refine_case
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner, standardize
from lsgsfw_plugins.refine_laplacian.standardized_l1 import MaskedPixels


def reference_loss(render: torch.Tensor, weights: torch.Tensor, standardized_query: torch.Tensor) -> torch.Tensor:
    """The refiner's tensor version of the loss (the twin the compiled one must equal)."""
    return ((standardize(render, weights) - standardized_query).abs().mean(-1) * weights).sum()


def case(dtype: torch.dtype, seed: int = 0, height: int = 24, width: int = 32, kept: float = 0.5):
    generator = torch.Generator().manual_seed(seed)
    raw = torch.rand(height, width, generator=generator, dtype=dtype) * (torch.rand(height, width, generator=generator) < kept)
    weights = raw / raw.sum()
    query = standardize(torch.rand(height, width, 3, generator=generator, dtype=dtype), weights)
    render = torch.rand(height, width, 3, generator=generator, dtype=dtype).requires_grad_(True)
    return render, weights, query


@pytest.mark.parametrize("dtype,tolerance", [(torch.float64, 1e-12), (torch.float32, 2e-5)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_value_and_gradient_equal_the_tensor_version(dtype, tolerance, seed):
    render, weights, query = case(dtype, seed)
    expected = reference_loss(render, weights, query)
    (expected_grad,) = torch.autograd.grad(expected, render)
    got = MaskedPixels(weights, query).loss(render)
    (got_grad,) = torch.autograd.grad(got, render)
    assert got.dtype == dtype and got.shape == ()
    assert float(got.detach()) == pytest.approx(float(expected.detach()), rel=tolerance)
    assert torch.allclose(got_grad, expected_grad, rtol=0, atol=tolerance * float(expected_grad.abs().max()))


def test_gradient_matches_finite_differences():
    render, weights, query = case(torch.float64, seed=3, height=6, width=5, kept=0.7)
    pixels = MaskedPixels(weights, query)
    assert torch.autograd.gradcheck(pixels.loss, (render,), eps=1e-7, atol=1e-6)


def test_pixels_without_weight_get_no_gradient_and_the_incoming_gradient_scales():
    render, weights, query = case(torch.float64, seed=4)
    loss = MaskedPixels(weights, query).loss(render)
    (grad,) = torch.autograd.grad(2.5 * loss, render)
    (unit,) = torch.autograd.grad(MaskedPixels(weights, query).loss(render), render)
    assert (grad[weights == 0] == 0).all() and (grad[weights > 0] != 0).any()
    assert torch.allclose(grad, 2.5 * unit)


def test_a_render_equal_to_the_query_up_to_gain_and_offset_has_zero_loss():
    render, weights, query = case(torch.float64, seed=5)
    image = torch.rand_like(query)
    pixels = MaskedPixels(weights, standardize(image, weights))
    assert float(pixels.loss(0.4 * image + 0.1)) == pytest.approx(0.0, abs=1e-4)  # the variance's 1e-6 floor
    assert float(pixels.loss(1.0 - image)) > 1.0  # an inverted image is far from it


def test_the_refiner_uses_it_only_where_it_computes_the_same_loss():
    """Compiled for fixed weights of a standardising mask (over the mask or per neighbourhood); the
    tensor loss otherwise (log_l1, a mask without standardisation, re-selected weights)."""
    renderer = MockRenderer()
    case = plane_refine_case(renderer)
    query, camera, start_pose = case.query, case.camera, case.init_cam_from_world

    def gathered(**options) -> list[bool]:
        refiner = LaplacianRefiner(LaplacianRefinerConfig(iterations=4, **options))
        seen = []
        original = refiner._loss
        refiner._loss = lambda rendered, start: (seen.append(start.pixels is not None), original(rendered, start))[1]
        result = refiner.refine(query, camera, start_pose, None, renderer)
        assert torch.isfinite(torch.as_tensor(result.loss_history)).all()
        return seen

    assert all(gathered(standardize_window=0))
    assert all(gathered())  # the finest level's neighbourhood standardisation has its compiled loss too
    assert all(gathered(standardize_window=5, standardize_window_levels="all"))
    assert not any(gathered(compiled_loss=False))
    assert not any(gathered(residual_loss="log_l1"))
    assert not any(gathered(mask="none"))
    assert not any(gathered(mask={"name": "authors_variance"}))


def test_a_refinement_follows_the_same_path_with_either_loss():
    """Adam on the mock plane, 30 steps (float32 renders): the compiled loss and the tensor loss
    give the same losses and final pose, to float32 rounding."""
    renderer = MockRenderer()
    case = plane_refine_case(renderer)
    query, camera, start_pose = case.query, case.camera, case.init_cam_from_world
    config = LaplacianRefinerConfig(iterations=30, early_stopping=False)
    compiled = LaplacianRefiner(config).refine(query, camera, start_pose, None, renderer)
    reference = LaplacianRefiner(dataclasses.replace(config, compiled_loss=False)).refine(query, camera, start_pose, None, renderer)
    assert compiled.loss_history == pytest.approx(reference.loss_history, rel=1e-3)
    assert torch.allclose(compiled.cam_from_world, reference.cam_from_world, atol=1e-5)


def test_weights_that_re_select_per_render_are_never_gathered():
    """A third-party mask's weights that override ``at`` count as re-selected without saying so."""
    from lsgsfw_plugins.refine_laplacian.masks import PixelWeights

    class Shifting(PixelWeights):
        def at(self, rgb):
            return self.weights.roll(1, 0)

    weights = torch.full((4, 5), 1 / 20)
    assert PixelWeights(weights).fixed and not Shifting(weights).fixed
