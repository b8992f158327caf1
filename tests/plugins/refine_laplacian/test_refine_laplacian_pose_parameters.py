"""The released code's reading of the refinement: absolute so(3) + camera centre, T_max of its own."""

import pytest
import torch

from lsgsfw.geometry import camera_center, center_error, rotation_error_deg
from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import RefinerContractSuite, plane_refine_case
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.pose_parameters import AbsoluteParameters
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner


def test_absolute_parameters_are_the_rotation_vector_and_the_centre():
    case = plane_refine_case()
    params = AbsoluteParameters(case.init_cam_from_world, LaplacianRefinerConfig())
    torch.testing.assert_close(params.pose(), case.init_cam_from_world, rtol=0.0, atol=1e-12)
    torch.testing.assert_close(params.center.detach(), camera_center(case.init_cam_from_world))
    with torch.no_grad():
        params.center += torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64)  # a centre step moves only the centre
    torch.testing.assert_close(camera_center(params.pose()), camera_center(case.init_cam_from_world) + torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64))
    torch.testing.assert_close(params.pose()[:3, :3], case.init_cam_from_world[:3, :3])


def test_absolute_steps_are_in_scene_units():
    """No depth unit: the first Adam step moves the centre by lr in each coordinate, whatever the scene's scale."""
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=2, pyramid_levels=1, level_split=[], pose_parameters="absolute", lr=0.01, early_stopping=False)
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    step = camera_center(result.pose_history[1]) - camera_center(result.pose_history[0])
    torch.testing.assert_close(step.abs(), torch.full((3,), 0.01, dtype=torch.float64), rtol=1e-3, atol=0.0)
    assert result.diagnostics["depth_scale"] is None


def test_scheduler_t_max_is_its_own_period():
    case = plane_refine_case()
    for t_max, expected in ((0, 20), (300, 300)):
        refiner = LaplacianRefiner(LaplacianRefinerConfig(iterations=20, scheduler_t_max=t_max))
        _, scheduler = refiner._optimizer(AbsoluteParameters(case.init_cam_from_world, refiner.cfg))
        assert scheduler.t_max == expected


def test_unknown_pose_parameters_are_rejected():
    with pytest.raises(ValueError, match="pose_parameters"):
        LaplacianRefiner(LaplacianRefinerConfig(pose_parameters="quaternion"))


def test_absolute_parameters_converge_on_the_plane():
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=80, pyramid_levels=1, level_split=[], pose_parameters="absolute", lr=0.005, early_stopping=False)
    result = LaplacianRefiner(cfg).refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    gt = case.gt_cam_from_world
    assert float(rotation_error_deg(result.cam_from_world, gt)) < 0.3 * float(rotation_error_deg(case.init_cam_from_world, gt))
    assert float(center_error(result.cam_from_world, gt)) < 0.3 * float(center_error(case.init_cam_from_world, gt))


class TestReleasedCodeReadingContract(RefinerContractSuite):
    @pytest.fixture
    def refiner(self):
        return LaplacianRefiner(LaplacianRefinerConfig(iterations=100, pyramid_levels=1, level_split=[], pose_parameters="absolute",
                                                       lr=0.005, scheduler_t_max=300, mask="authors_variance", patience=50, min_delta=0.0))
