"""Densification: MCMC relocation and growth, ADC clone / split / prune, and Adam's moments carried along."""

from __future__ import annotations

from dataclasses import replace

import torch

from lsgsfw.fit.config import DensifyConfig, LearningRateConfig
from lsgsfw.fit.densify_adc import AdaptiveDensityControl
from lsgsfw.fit.densify_mcmc import MCMCDensifier, relocated_opacity_and_scale
from lsgsfw.fit.optim import ADAM_EPS, GaussianOptimizer, exponential_lr, fast_adam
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

    def test_fast_adam_steps_as_the_plain_loop(self):
        """Fused (or multi-tensor) Adam: the plain implementation's update over a few steps, with a
        learning rate that changes between them, as the means' does."""
        g = torch.Generator().manual_seed(3)
        start = [torch.randn(50, 3, generator=g), torch.randn(50, 15, 3, generator=g)]
        grads = [[torch.randn(t.shape, generator=g) for t in start] for _ in range(4)]
        ends = []
        for make in (fast_adam, lambda groups: torch.optim.Adam(groups, lr=0.0, eps=ADAM_EPS, foreach=False)):
            tensors = [t.clone().requires_grad_(True) for t in start]
            adam = make([{"params": [t], "lr": 1e-2} for t in tensors])
            assert make is not fast_adam or adam.defaults["fused"] or adam.defaults["foreach"]
            for step, step_grads in enumerate(grads):
                adam.param_groups[0]["lr"] = 1e-2 * 0.5 ** step
                for t, grad in zip(tensors, step_grads):
                    t.grad = grad.clone()
                adam.step()
            ends.append([t.detach() for t in tensors])
        for fast, plain in zip(*ends):
            assert torch.allclose(fast, plain, rtol=1e-5, atol=1e-6)
            assert not torch.equal(fast, torch.zeros_like(fast))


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


def test_adc_screen_gradient_from_3d_matches_the_projected_means_gradient():
    """The proxy (3D mean gradient x depth / focal, in NDC) against the true gradient of the loss
    with respect to renderer=torch's projected 2D means, on the tiny grid scene."""
    from lsgsfw.testing.scenes import ground_grid_scene, nadir_pose, tiny_camera
    from lsgsfw_plugins.renderer_torch.rasterize import rasterize
    from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer

    camera, pose = tiny_camera(32, 24), nadir_pose(2.5, 0.1, -0.1).float()
    truth = ground_grid_scene(size=12, spacing=0.25, seed=3)
    target = TorchRenderer().render(truth, camera, pose).rgb.detach()
    params = GaussianParameters.from_scene(ground_grid_scene(size=12, spacing=0.25, seed=5), 0)
    with torch.no_grad():
        params.means += 0.03 * torch.randn(params.means.shape, generator=torch.Generator().manual_seed(0))
    renderer = TorchRenderer()
    proj = renderer.project(params.scene(), camera, pose[None])
    proj.means2d.retain_grad()
    rgb, _, _ = rasterize(proj, 1, camera.width, camera.height, torch.zeros(3), renderer.tile_size_for(proj), 1 << 18)
    (rgb[0] - target).abs().mean().backward()
    true_norm = torch.zeros(len(params))
    ndc = proj.means2d.grad * torch.tensor([camera.width / 2, camera.height / 2])
    true_norm[proj.gaussian_index] = ndc.norm(dim=-1)

    densifier = AdaptiveDensityControl(DensifyConfig(strategy="adc"), 100, extent=1.0, generator=torch.Generator())
    densifier.after_backward(params, {"cam_from_world": pose, "camera": camera})
    proxy = densifier.grad_sum
    seen = true_norm > 1e-6
    ratio = proxy[seen] / true_norm[seen]
    assert int(seen.sum()) > 50
    assert 0.8 < float(ratio.median()) < 1.25, ratio.median()
    assert float(torch.corrcoef(torch.stack([proxy[seen], true_norm[seen]]))[0, 1]) > 0.9
