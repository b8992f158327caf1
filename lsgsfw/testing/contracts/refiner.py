"""Contract suite of the Refiner interface (Phase 3), on the MockRenderer's textured plane.

Subclass :class:`RefinerContractSuite` and provide a ``refiner`` fixture (configured for a
64x48 query, about 100 iterations)::

    class TestMyRefinerContract(RefinerContractSuite):
        @pytest.fixture
        def refiner(self):
            return MyRefiner(cfg)

:class:`NonFiniteRenderer` is a renderer double for the NaN/inf guards.
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch

from ...geometry import apply_increment, center_error, look_at, rotation_error_deg
from ...types import Camera, RenderOutput
from ..mock_renderer import MockRenderer
from ._common import MockPlaneFixtures, is_rigid_pose
from ..scenes import tiny_camera


@dataclass
class PlaneRefineCase:
    """A query of the z = 0 plane, its pose and a perturbed start."""

    query: torch.Tensor  # [H, W, 3]
    camera: Camera
    gt_cam_from_world: torch.Tensor  # [4, 4]
    init_cam_from_world: torch.Tensor  # [4, 4]


def plane_refine_case(
    renderer: MockRenderer | None = None,
    camera: Camera | None = None,
    perturbation: tuple[float, ...] = (0.05, -0.04, 0.08, 0.01, -0.015, 0.008),
) -> PlaneRefineCase:
    """An oblique view of the plane (about 3.3 units away) and ``se3_exp(perturbation) @ gt`` as start.

    The default perturbation is about 1.1 deg and 0.1 units (3 % of the distance).
    """
    renderer = renderer or MockRenderer()
    camera = camera or tiny_camera(64, 48)
    gt = look_at(torch.tensor([0.3, -1.6, 2.6]), torch.tensor([0.2, 0.4, 0.0]))
    query = renderer.render(None, camera, gt).rgb.float()
    init = apply_increment(torch.tensor(perturbation, dtype=torch.float64), gt)
    return PlaneRefineCase(query, camera, gt, init)


class _NanGradient(torch.autograd.Function):
    """Identity forward; NaN gradient backward."""

    @staticmethod
    def forward(ctx, x):
        return x.clone()

    @staticmethod
    def backward(ctx, grad):
        return torch.full_like(grad, float("nan"))


class NonFiniteRenderer(MockRenderer):
    """The MockRenderer, broken after ``good_calls`` renders.

    ``mode="loss"``: the colours become NaN (so the loss is NaN); ``mode="gradient"``: the
    colours stay finite but their gradient is NaN; ``mode="inf"``: the colours become +inf.
    """

    def __init__(self, good_calls: int = 3, mode: str = "loss") -> None:
        super().__init__()
        if mode not in ("loss", "gradient", "inf"):
            raise ValueError(f"mode must be loss, gradient or inf, got {mode!r}")
        self.good_calls = good_calls
        self.mode = mode

    def render(self, scene, camera, cam_from_world, background=None) -> RenderOutput:
        out = super().render(scene, camera, cam_from_world, background)
        if self.calls > self.good_calls:
            if self.mode == "loss":
                out.rgb = out.rgb * float("nan")
            elif self.mode == "inf":
                out.rgb = out.rgb + float("inf")
            else:
                out.rgb = _NanGradient.apply(out.rgb)
        return out


class RefinerContractSuite(MockPlaneFixtures):
    """Promises of every Refiner; the subclass provides the ``refiner`` fixture."""

    #: starting at the ground truth, the result stays within these errors (deg, scene units)
    gt_tolerance: tuple[float, float] = (0.1, 0.01)  # a 32x24 refinement has ~2 deg pixels
    #: from the default perturbation, both errors must shrink at least by this factor
    improvement_factor: float = 0.5

    @pytest.fixture
    def plane_case(self, mock_renderer) -> PlaneRefineCase:
        return plane_refine_case(mock_renderer)

    def test_result_fields_and_history_shapes(self, refiner, plane_case, scene, mock_renderer):
        result = refiner.refine(plane_case.query, plane_case.camera, plane_case.init_cam_from_world, scene, mock_renderer)
        assert result.cam_from_world.shape == (4, 4) and is_rigid_pose(result.cam_from_world)
        T = result.pose_history.shape[0]
        assert T >= 1
        assert result.pose_history.shape == (T, 4, 4)
        assert result.loss_history.shape == (T,)
        assert torch.isfinite(result.pose_history).all() and torch.isfinite(result.loss_history).all()
        assert isinstance(result.best_loss, float) and result.best_loss == result.best_loss and result.best_loss >= 0
        assert isinstance(result.stop_reason, str) and isinstance(result.diagnostics, dict)

    def test_inputs_are_not_modified(self, refiner, plane_case, scene, mock_renderer):
        init = plane_case.init_cam_from_world.clone()
        query = plane_case.query.clone()
        refiner.refine(plane_case.query, plane_case.camera, plane_case.init_cam_from_world, scene, mock_renderer)
        assert torch.equal(init, plane_case.init_cam_from_world) and torch.equal(query, plane_case.query)

    def test_starting_at_ground_truth_stays_there(self, refiner, plane_case, scene, mock_renderer):
        result = refiner.refine(plane_case.query, plane_case.camera, plane_case.gt_cam_from_world, scene, mock_renderer)
        rot = float(rotation_error_deg(result.cam_from_world, plane_case.gt_cam_from_world))
        ctr = float(center_error(result.cam_from_world, plane_case.gt_cam_from_world))
        assert rot < self.gt_tolerance[0] and ctr < self.gt_tolerance[1], f"moved away from GT: {rot:.4f} deg, {ctr:.4f}"

    def test_improves_a_small_perturbation(self, refiner, plane_case, scene, mock_renderer):
        gt, init = plane_case.gt_cam_from_world, plane_case.init_cam_from_world
        result = refiner.refine(plane_case.query, plane_case.camera, init, scene, mock_renderer)
        rot0, ctr0 = float(rotation_error_deg(init, gt)), float(center_error(init, gt))
        rot, ctr = float(rotation_error_deg(result.cam_from_world, gt)), float(center_error(result.cam_from_world, gt))
        assert rot < self.improvement_factor * rot0, f"rotation error {rot0:.4f} -> {rot:.4f} deg"
        assert ctr < self.improvement_factor * ctr0, f"centre error {ctr0:.4f} -> {ctr:.4f}"

    @pytest.mark.parametrize("mode", ["loss", "gradient", "inf"])
    def test_non_finite_values_stop_and_keep_the_best_pose(self, refiner, plane_case, scene, mode):
        renderer = NonFiniteRenderer(good_calls=4, mode=mode)
        result = refiner.refine(plane_case.query, plane_case.camera, plane_case.init_cam_from_world, scene, renderer)
        assert is_rigid_pose(result.cam_from_world)
        assert result.stop_reason.startswith("non_finite"), result.stop_reason
        assert torch.isfinite(result.pose_history).all() and torch.isfinite(result.loss_history).all()
        assert result.pose_history.shape[0] <= 4
        # the best pose is the initial pose or one of the (finite) poses that were tried
        tried = torch.cat([plane_case.init_cam_from_world[None].double(), result.pose_history.double()])
        assert ((tried - result.cam_from_world.double()).abs().flatten(1).max(1).values < 1e-9).any()

    def test_non_finite_from_the_first_render_returns_the_initial_pose(self, refiner, plane_case, scene):
        renderer = NonFiniteRenderer(good_calls=0, mode="loss")
        result = refiner.refine(plane_case.query, plane_case.camera, plane_case.init_cam_from_world, scene, renderer)
        assert torch.allclose(result.cam_from_world.double(), plane_case.init_cam_from_world.double())
        assert result.stop_reason.startswith("non_finite")
