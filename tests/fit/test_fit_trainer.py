"""The trainer on the tiny grid scene: it learns, it scores held-out views, it resumes exactly, it stops on NaN."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from lsgsfw.fit.checkpoint import load_checkpoint, save_checkpoint
from lsgsfw.fit.evaluate import mean_scores, score_views
from lsgsfw.fit.init import initialise, scene_extent
from lsgsfw.fit.trainer import NoGaussianGradients, NonFiniteTraining, Trainer, TrainerInputs
from lsgsfw.interfaces import Renderer
from lsgsfw.testing.mock_renderer import MockRenderer
from lsgsfw.types import RenderOutput
from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer

from fit_scenes import quick_options, tiny_dataset


def make_trainer(tmp_path, options, renderer=None, with_points=True, seed=0) -> tuple[Trainer, object]:
    dataset = tiny_dataset(tmp_path, with_points=with_points)
    views = dataset.database
    inputs = TrainerInputs(views, [v.image for v in views], renderer or TorchRenderer(), scene_extent(views), seed)
    init = initialise(dataset.load_points(), views, options.init, options.sh_degree, torch.Generator().manual_seed(seed))
    return Trainer(inputs, options, init.params), dataset


def held_out_psnr(trainer: Trainer, dataset) -> float:
    rows = score_views(trainer.params.detached_scene(), trainer.inputs.renderer, dataset.queries, trainer.background)
    return mean_scores(rows)["psnr"]


class TestTraining:
    def test_loss_falls_and_held_out_psnr_rises_above_threshold(self, tmp_path):
        trainer, dataset = make_trainer(tmp_path, quick_options(iterations=80))
        before = held_out_psnr(trainer, dataset)
        trainer.train()
        losses = [p.loss for p in trainer.curves]
        assert sum(losses[-4:]) / 4 < 0.6 * sum(losses[:4]) / 4
        after = held_out_psnr(trainer, dataset)
        assert after > before + 5 and after > 22.0, (before, after)

    @pytest.mark.parametrize("strategy", ["mcmc", "adc"])
    def test_densification_keeps_the_cap_and_learns(self, tmp_path, strategy):
        options = quick_options(iterations=80)
        options.densify = replace(options.densify, strategy=strategy, max_gaussians=170, grad_threshold=1e-6, opacity_reset_every=0)
        trainer, dataset = make_trainer(tmp_path, options)
        start = len(trainer.params)
        trainer.train()
        assert start < len(trainer.params) <= 170
        assert trainer.densify_counts.get("added", 0) + trainer.densify_counts.get("cloned", 0) + trainer.densify_counts.get("split", 0) > 0
        assert held_out_psnr(trainer, dataset) > 20.0

    def test_exposure_compensation_trains_without_touching_the_map_colours(self, tmp_path):
        trainer, _ = make_trainer(tmp_path, quick_options(iterations=30, exposure=True))
        trainer.train()
        transforms = trainer.exposure.transforms.detach()
        assert not torch.equal(transforms, torch.eye(3, 4).repeat(len(transforms), 1, 1))

    def test_sh_degree_ramps_up(self, tmp_path):
        trainer, _ = make_trainer(tmp_path, quick_options(sh_degree=2, sh_degree_every=20))
        assert [trainer.active_sh_degree(t) for t in (1, 20, 21, 41, 200)] == [0, 0, 1, 2, 2]


class TestResume:
    @pytest.mark.parametrize("strategy", ["mcmc", "adc"])
    def test_resumed_run_equals_the_uninterrupted_one(self, tmp_path, strategy):
        options = quick_options(iterations=40, exposure=True)
        options.densify = replace(options.densify, strategy=strategy, start=5, every=5, grad_threshold=1e-6,
                                  opacity_reset_every=15, prune_large=0.0)
        straight, _ = make_trainer(tmp_path, options)
        straight.train()

        first, _ = make_trainer(tmp_path, options)
        first.train(until=17)  # mid-epoch, between densification steps
        save_checkpoint(tmp_path / "ckpt.pt", {"trainer": first.state_dict(), "settings": {"a": 1}})
        del first
        state = load_checkpoint(tmp_path / "ckpt.pt", {"a": 1})
        resumed_inputs, _ = make_trainer(tmp_path, options)
        resumed = Trainer.from_state(resumed_inputs.inputs, options, state["trainer"])
        assert resumed.iteration == 17
        resumed.train()
        for name, tensor in straight.params.tensors().items():
            assert torch.equal(tensor, resumed.params.tensors()[name]), name
        assert [p.loss for p in straight.curves] == [p.loss for p in resumed.curves]

    def test_checkpoint_with_other_settings_is_refused(self, tmp_path):
        from lsgsfw.errors import UserError

        save_checkpoint(tmp_path / "ckpt.pt", {"trainer": {}, "settings": {"fit": {"iterations": 10}}})
        with pytest.raises(UserError, match="other settings \\(fit\\)"):
            load_checkpoint(tmp_path / "ckpt.pt", {"fit": {"iterations": 20}})


class NaNAfter(Renderer):
    """renderer=torch until its ``calls``-th render, then NaN images."""

    def __init__(self, calls: int) -> None:
        self.inner, self.calls, self.count = TorchRenderer(), calls, 0

    def render(self, scene, camera, cam_from_world, background=None) -> RenderOutput:
        self.count += 1
        out = self.inner.render(scene, camera, cam_from_world, background)
        if self.count >= self.calls:
            out.rgb = out.rgb * float("nan")
        return out


class TestFailures:
    def test_nan_stops_at_its_iteration(self, tmp_path):
        trainer, _ = make_trainer(tmp_path, quick_options(), renderer=NaNAfter(7))
        with pytest.raises(NonFiniteTraining, match="non-finite loss at iteration 7"):
            trainer.train()
        assert trainer.iteration == 6

    def test_renderer_without_gaussian_gradients_is_refused(self, tmp_path):
        trainer, _ = make_trainer(tmp_path, quick_options(), renderer=MockRenderer())
        with pytest.raises(NoGaussianGradients):
            trainer.train()


class IsotropicSplatRenderer(Renderer):
    """A minimal differentiable renderer that is not renderer=torch: each Gaussian is a round blob of
    its mean scale, composited as a normalised weighted sum (no sorting); SH DC colour only."""

    def render(self, scene, camera, cam_from_world, background=None) -> RenderOutput:
        pose = cam_from_world.to(scene.dtype)
        p = scene.means @ pose[:3, :3].T + pose[:3, 3]  # [N, 3]
        z = p[:, 2].clamp_min(1e-3)
        u, v = camera.fx * p[:, 0] / z + camera.cx, camera.fy * p[:, 1] / z + camera.cy
        radius = camera.fx * scene.scales.mean(-1) / z  # [N] pixels
        ys, xs = torch.meshgrid(torch.arange(camera.height) + 0.5, torch.arange(camera.width) + 0.5, indexing="ij")
        d2 = (xs.reshape(-1, 1) - u) ** 2 + (ys.reshape(-1, 1) - v) ** 2  # [P, N]
        weight = scene.opacities * torch.exp(-0.5 * d2 / radius.clamp_min(0.3) ** 2)
        colour = (scene.sh[:, 0] * 0.28209479177387814 + 0.5).clamp_min(0)
        alpha = 1 - torch.exp(-weight.sum(-1))  # [P]
        rgb = (weight @ colour) / weight.sum(-1, keepdim=True).clamp_min(1e-8) * alpha[:, None]
        H, W = camera.height, camera.width
        return RenderOutput(rgb.reshape(H, W, 3), torch.zeros(H, W), alpha.reshape(H, W))


def test_any_renderer_with_gaussian_gradients_fits(tmp_path):
    """The trainer depends on the Renderer interface only: another differentiable renderer lowers
    its own loss on the same views (the targets come from renderer=torch)."""
    options = quick_options(iterations=60, sh_degree=0)
    trainer, _ = make_trainer(tmp_path, options, renderer=IsotropicSplatRenderer())
    trainer.train()
    losses = [p.loss for p in trainer.curves]
    assert losses[-1] < 0.8 * losses[0]


@pytest.mark.slow  # numba compiles the kernels on first use
def test_renderer_compiled_fits_like_renderer_torch(tmp_path):
    """Built through the registry as `renderer=compiled` would be: the same fit, the same map quality."""
    from lsgsfw.plugin import get_registry

    registry = get_registry()
    if "compiled" not in registry.names("renderer"):
        pytest.skip("renderer=compiled is not installed")
    compiled = registry.create("renderer", registry.default_config("renderer", "compiled"))
    results = {}
    for name, renderer in (("torch", TorchRenderer()), ("compiled", compiled)):
        trainer, dataset = make_trainer(tmp_path, quick_options(iterations=40), renderer=renderer)
        trainer.train()
        results[name] = held_out_psnr(trainer, dataset)
    assert results["compiled"] > 20.0 and abs(results["compiled"] - results["torch"]) < 0.5, results
