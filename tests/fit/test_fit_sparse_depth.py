"""fit.depth_weight: the rendered depth held to the depth of the sparse points the fit starts from."""

from __future__ import annotations

import pytest
import torch

from lsgsfw.fit.checkpoint import load_checkpoint, save_checkpoint
from lsgsfw.fit.init import initialise, scene_extent
from lsgsfw.fit.sparse_depth import RELATIVE_CUTOFF, SparseDepth
from lsgsfw.fit.trainer import Trainer, TrainerInputs
from lsgsfw.geometry import look_at
from lsgsfw.types import Camera, View
from lsgsfw_plugins.renderer_torch.renderer import TorchRenderer

from fit_scenes import quick_options, tiny_dataset


def nadir_view() -> View:
    """A 32x24 camera 10 units above the origin, looking down."""
    camera = Camera.from_fxfycxcy(32, 24, 30.0, 30.0, 16.0, 12.0)
    return View(name="nadir", camera=camera, cam_from_world=look_at(torch.tensor([0.0, 0.0, 10.0]), torch.tensor([0.0, 0.0, 0.0])))


def test_points_project_to_their_pixel_and_depth_and_the_others_are_left_out():
    view = nadir_view()
    points = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 4.0], [100.0, 0.0, 0.0], [0.0, 0.0, 20.0]])  # centre, higher, outside, behind
    (pixel, depth), = SparseDepth(points, [view]).targets
    assert pixel.tolist() == [12 * 32 + 16, 12 * 32 + 16]  # the principal point's pixel, row-major
    assert depth.tolist() == pytest.approx([10.0, 6.0])


def test_the_loss_is_the_mean_relative_error_of_the_usable_points():
    view = nadir_view()
    points = torch.tensor([[0.0, 0.0, 0.0], [2.0, 1.0, 0.0], [-2.0, -1.0, 0.0]])
    term = SparseDepth(points, [view])
    pixels = term.targets[0][0]
    depth = torch.full((24, 32), 10.0, requires_grad=True)
    alpha = torch.ones(24, 32)
    assert float(term.loss(0, depth, alpha).detach()) == 0.0
    wrong = depth.detach().clone()
    wrong.view(-1)[pixels[0]] = 10.3  # 3 % off: counted
    wrong.view(-1)[pixels[1]] = 10.0 * (1 + 2 * RELATIVE_CUTOFF)  # another surface: left out
    wrong.requires_grad_(True)
    loss = term.loss(0, wrong, alpha)
    assert float(loss.detach()) == pytest.approx(0.03 / 2, rel=1e-5)  # the two usable points: 3 % and 0
    loss.backward()
    assert wrong.grad.view(-1)[pixels[0]] > 0 and wrong.grad.view(-1)[pixels[1]] == 0
    uncovered = alpha.clone()
    uncovered.view(-1)[pixels] = 0.1
    assert float(term.loss(0, wrong, uncovered).detach()) == 0.0  # no covered pixel: nothing to pull


def make_trainer(tmp_path, options, seed=0):
    dataset = tiny_dataset(tmp_path, with_points=True)
    views = dataset.database
    inputs = TrainerInputs(views, [v.image for v in views], TorchRenderer(), scene_extent(views), seed)
    init = initialise(dataset.load_points(), views, options.init, options.sh_degree, torch.Generator().manual_seed(seed))
    return Trainer(inputs, options, init.params, depth_points=init.params.means.detach().clone())


def depth_error(trainer: Trainer, term: SparseDepth) -> float:
    """Mean relative depth error at the points over the training views (no cut-off)."""
    scene, errors = trainer.params.detached_scene(), []
    for index, view in enumerate(trainer.inputs.views):
        out = trainer.inputs.renderer.render(scene, view.camera, view.cam_from_world.float())
        pixel, target = term.targets[index]
        errors.append(((out.depth.reshape(-1)[pixel] - target).abs() / target).mean())
    return float(torch.stack(errors).mean())


def test_the_term_keeps_the_rendered_depth_at_the_points(tmp_path):
    """The same fit with and without the term: with it, the depth at the points stays closer to theirs."""
    held = make_trainer(tmp_path, quick_options(iterations=40, depth_weight=1.0))
    free = make_trainer(tmp_path, quick_options(iterations=40))
    assert held.sparse_depth is not None and free.sparse_depth is None  # depth_weight 0: no term
    held.train()
    free.train()
    assert depth_error(held, held.sparse_depth) < depth_error(free, held.sparse_depth)


def test_the_points_are_resumed_with_the_checkpoint(tmp_path):
    options = quick_options(iterations=20, depth_weight=0.5)
    straight = make_trainer(tmp_path, options)
    straight.train()
    first = make_trainer(tmp_path, options)
    first.train(until=9)
    save_checkpoint(tmp_path / "ckpt.pt", {"trainer": first.state_dict(), "settings": {}})
    state = load_checkpoint(tmp_path / "ckpt.pt", {})
    resumed = Trainer.from_state(make_trainer(tmp_path, options).inputs, options, state["trainer"])
    assert resumed.sparse_depth is not None and torch.equal(resumed.depth_points, first.depth_points)
    resumed.train()
    assert [p.loss for p in straight.curves] == [p.loss for p in resumed.curves]
