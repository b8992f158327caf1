"""Densification: MCMC relocation and growth, ADC clone / split / prune, and Adam's moments carried along."""

from __future__ import annotations

from dataclasses import replace

import torch

from lsgsfw.fit.config import DensifyConfig, LearningRateConfig
from lsgsfw.fit.densify_adc import AdaptiveDensityControl
from lsgsfw.fit.densify_mcmc import MCMCDensifier, relocated_opacity_and_scale
from lsgsfw.fit.optim import GaussianOptimizer, exponential_lr
from lsgsfw.fit.params import GaussianParameters


def params_with(opacities: list[float], scale: float = 0.1) -> GaussianParameters:
    n = len(opacities)
    g = torch.Generator().manual_seed(0)
    o = torch.tensor(opacities)
    return GaussianParameters.from_tensors(
        means=torch.randn(n, 3, generator=g), log_scales=torch.full((n, 3), scale).log(), quats=torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
        opacity_logits=torch.logit(o), sh_dc=torch.randn(n, 1, 3, generator=g), sh_rest=torch.zeros(n, 3, 3))


def stepped_optimizer(params: GaussianParameters) -> GaussianOptimizer:
    optimizer = GaussianOptimizer(params, LearningRateConfig(), extent=1.0, iterations=100)
    loss = sum(t.square().sum() for t in params.tensors().values())
    loss.backward()
    optimizer.step()
    optimizer.zero_grad()
    return optimizer


class TestRelocatedOpacityAndScale:
    def test_one_copy_changes_nothing(self):
        o, s = torch.tensor([0.3, 0.9]), torch.rand(2, 3)
        new_o, new_s = relocated_opacity_and_scale(o, s, torch.tensor([1, 1]))
        assert torch.allclose(new_o, o, atol=1e-6) and torch.allclose(new_s, s, atol=1e-6)

    def test_copies_composite_to_the_original_opacity(self):
        o = torch.tensor([0.2, 0.5, 0.95])
        n = torch.tensor([2, 3, 5])
        new_o, new_s = relocated_opacity_and_scale(o, torch.ones(3, 3), n)
        assert torch.allclose(1 - (1 - new_o) ** n, o, atol=1e-6)  # n stacked copies at the centre
        assert bool((new_s[:, 0] > 0).all())


class TestExponentialLr:
    def test_ends_and_middle(self):
        assert abs(exponential_lr(1e-2, 1e-4, 0.0) - 1e-2) < 1e-12
        assert abs(exponential_lr(1e-2, 1e-4, 1.0) - 1e-4) < 1e-12
        assert abs(exponential_lr(1e-2, 1e-4, 0.5) - 1e-3) < 1e-12


class TestGaussianOptimizer:
    def test_keep_and_append_carry_the_moments(self):
        params = params_with([0.5, 0.6, 0.7])
        optimizer = stepped_optimizer(params)
        before = optimizer.adam.state[params.means]["exp_avg"].clone()
        optimizer.keep(torch.tensor([True, False, True]))
        optimizer.append({name: t.detach()[:1] for name, t in params.tensors().items()})
        after = optimizer.adam.state[optimizer.params.means]["exp_avg"]
        assert len(optimizer.params) == 3
        assert torch.equal(after[:2], before[[0, 2]]) and bool((after[2] == 0).all())
        assert optimizer.adam.param_groups[0]["params"][0] is optimizer.params.means


class TestMCMC:
    def test_dead_gaussians_move_onto_live_ones(self):
        params = params_with([0.001, 0.8, 0.002, 0.6])
        optimizer = stepped_optimizer(params)
        densifier = MCMCDensifier(DensifyConfig(), 100, torch.Generator().manual_seed(0))
        assert densifier.relocate(optimizer) == 2
        means = optimizer.params.means.detach()
        live_means = means[[1, 3]]
        for dead in (0, 2):
            assert any(torch.equal(means[dead], m) for m in live_means)
        assert bool((torch.sigmoid(optimizer.params.opacity_logits) > 0.005).all())

    def test_growth_stops_at_the_cap(self):
        params = params_with([0.5] * 20)
        optimizer = stepped_optimizer(params)
        densifier = MCMCDensifier(DensifyConfig(growth=0.5, max_gaussians=25), 100, torch.Generator().manual_seed(0))
        assert densifier.grow(optimizer) == 5
        assert densifier.grow(optimizer) == 0
        assert len(optimizer.params) == 25


class TestADC:
    def _densifier(self, params, **cfg) -> AdaptiveDensityControl:
        densifier = AdaptiveDensityControl(replace(DensifyConfig(strategy="adc"), **cfg), 100, extent=1.0, generator=torch.Generator().manual_seed(0))
        densifier.grad_sum = torch.tensor([1.0, 1.0, 0.0, 1.0])
        densifier.seen = torch.ones(4)
        return densifier

    def test_clone_small_split_large_prune_transparent(self):
        params = params_with([0.5, 0.5, 0.5, 0.001])
        with torch.no_grad():
            params.log_scales[1] = torch.tensor(0.5).log()  # large: > 0.01 x extent -> split
            params.log_scales[0] = torch.tensor(0.001).log()  # small -> clone
            params.log_scales[3] = torch.tensor(0.001).log()
        optimizer = stepped_optimizer(params)
        parent_scale = float(torch.exp(params.log_scales.detach()[1]).max())
        counts = self._densifier(params).densify_and_prune(optimizer, prune_large=False)
        assert counts["cloned"] == 2 and counts["split"] == 1  # Gaussian 3 is cloned too, then both copies pruned
        # 4 + 2 clones + 2 children - 1 split parent - 2 transparent (Gaussian 3 and its clone)
        assert len(optimizer.params) == 5
        scales = torch.exp(optimizer.params.log_scales.detach()).amax(-1)
        assert torch.isclose(scales, torch.tensor(parent_scale / 1.6)).sum() == 2

    def test_the_cap_keeps_the_strongest_gradients(self):
        params = params_with([0.5, 0.5, 0.5, 0.5], scale=0.001)
        optimizer = stepped_optimizer(params)
        densifier = self._densifier(params, max_gaussians=5)
        densifier.grad_sum = torch.tensor([1.0, 3.0, 0.0, 2.0])
        means = params.means.detach().clone()
        counts = densifier.densify_and_prune(optimizer, prune_large=False)
        assert counts["cloned"] == 1 and len(optimizer.params) == 5
        assert torch.equal(optimizer.params.means.detach()[4], means[1])
