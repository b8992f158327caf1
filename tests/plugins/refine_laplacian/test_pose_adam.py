"""PoseAdam and CosineSchedule follow torch.optim.Adam and CosineAnnealingLR bit for bit."""

import pytest
import torch

from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import plane_refine_case
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.pose_adam import CosineSchedule, PoseAdam
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner


@pytest.mark.parametrize("t_max", [7, 40])  # 7: past the cosine's trough and up again
def test_steps_and_learning_rates_equal_torch_optim(t_max):
    generator = torch.Generator().manual_seed(0)
    ours = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    theirs = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    adam, reference = PoseAdam([ours], lr=0.018), torch.optim.Adam([theirs], lr=0.018)
    schedule = CosineSchedule(adam, t_max=t_max, eta_min=0.001)
    reference_schedule = torch.optim.lr_scheduler.CosineAnnealingLR(reference, T_max=t_max, eta_min=0.001)
    for _ in range(20):
        grad = torch.randn(6, dtype=torch.float64, generator=generator) * 10 ** torch.randint(-6, 2, (1,), generator=generator)
        ours.grad, theirs.grad = grad.clone(), grad.clone()
        adam.step()
        reference.step()
        schedule.step()
        reference_schedule.step()
        assert torch.equal(ours, theirs)
        assert adam.lr == reference.param_groups[0]["lr"]


def test_a_parameter_without_gradient_is_left_alone():
    still, moving = torch.ones(3, requires_grad=True), torch.ones(3, requires_grad=True)
    adam = PoseAdam([still, moving], lr=0.1)
    moving.grad = torch.ones(3)
    adam.step()
    assert torch.equal(still, torch.ones(3)) and bool((moving < 1).all())
    adam.zero_grad()
    assert moving.grad is None


def test_a_refinement_follows_the_torch_optim_trajectory(monkeypatch):
    """The whole mock-plane refinement, with torch.optim swapped back in, gives the same poses."""
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=30, pyramid_levels=2)
    ours = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())

    def torch_optimizer(self, pose):
        optimizer = torch.optim.Adam(pose.parameters(), lr=self.cfg.lr)
        return optimizer, torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=self.cfg.iterations, eta_min=self.cfg.lr_min)

    monkeypatch.setattr(LaplacianRefiner, "_optimizer", torch_optimizer)
    theirs = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert torch.equal(ours.pose_history, theirs.pose_history) and torch.equal(ours.cam_from_world, theirs.cam_from_world)
