"""Contract suite of the Searcher interface (Phase 2b), on the MockRenderer's textured plane.

Subclass :class:`SearcherContractSuite` and provide a ``searcher`` fixture::

    class TestMySearcherContract(SearcherContractSuite):
        @pytest.fixture
        def searcher(self):
            return MySearcher(cfg)

:func:`plane_search_problem` builds a problem with a known answer for other tests too.
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch

from ...geometry import camera_center, look_at, so3_exp
from ...types import Camera, SearchProblem
from ..mock_renderer import MockRenderer
from ._common import MockPlaneFixtures, is_rigid_pose
from ..scenes import tiny_camera


@dataclass
class PlaneSearchCase:
    """A search problem on the z = 0 plane and its answer."""

    problem: SearchProblem
    gt_cam_from_world: torch.Tensor  # [4, 4]
    gt_distance: float  # |C_gt - P|: the distance the search should find along the ray


def plane_search_problem(
    renderer: MockRenderer | None = None,
    camera: Camera | None = None,
    query_center: tuple[float, float, float] = (0.3, -1.6, 2.6),
    query_target: tuple[float, float, float] = (0.2, 0.4, 0.0),
    ref_offset: tuple[float, float, float] = (0.6, 0.4, 0.9),
    rotation_error_deg: float = 0.0,
) -> PlaneSearchCase:
    """A Phase-2 problem whose anchor P is exactly where the query's central ray meets the plane.

    The query is rendered at ``look_at(query_center, query_target)``; the reference camera sits
    at ``query_center + ref_offset`` looking at P. ``rotation_error_deg`` tilts the given query
    rotation about the camera x axis (a wrong relative-pose estimate).
    """
    renderer = renderer or MockRenderer()
    camera = camera or tiny_camera(64, 48)
    gt = look_at(torch.tensor(query_center), torch.tensor(query_target))
    query = renderer.render(None, camera, gt).rgb.float()  # [H, W, 3]
    pixel = torch.tensor([camera.cx, camera.cy], dtype=torch.float64)  # continuous coords of the centre ray
    center = camera_center(gt)
    ray = gt[:3, :3].T @ (torch.linalg.inv(camera.K) @ torch.tensor([pixel[0], pixel[1], 1.0], dtype=torch.float64))
    anchor = center - center[2] / ray[2] * ray  # [3] hit of the centre ray on z = 0
    ref = look_at(center + torch.tensor(ref_offset, dtype=torch.float64), anchor)
    ref_render = renderer.render(None, camera, ref)
    anchor_depth = float((ref[:3, :3] @ anchor + ref[:3, 3])[2])
    rotation = gt[:3, :3]
    if rotation_error_deg:
        tilt = so3_exp(torch.tensor([torch.deg2rad(torch.tensor(rotation_error_deg)).item(), 0.0, 0.0], dtype=torch.float64))
        rotation = tilt @ rotation
    problem = SearchProblem(
        query=query,
        camera=camera,
        query_rotation=rotation,
        query_pixel=pixel,
        anchor_world=anchor,
        anchor_depth=anchor_depth,
        ref_cam_from_world=ref,
        ref_render=ref_render,
        ref_camera=camera,
    )
    return PlaneSearchCase(problem, gt, float((center - anchor).norm()))


class SearcherContractSuite(MockPlaneFixtures):
    """Promises of every Searcher; the subclass provides the ``searcher`` fixture."""

    #: the recovered centre must be within this fraction of the true anchor distance
    center_tolerance: float = 0.1

    @pytest.fixture
    def plane_case(self, mock_renderer) -> PlaneSearchCase:
        return plane_search_problem(mock_renderer)

    def test_result_fields(self, searcher, plane_case, scene, mock_renderer):
        result = searcher.search(plane_case.problem, scene, mock_renderer)
        assert result.cam_from_world.shape == (4, 4)
        assert is_rigid_pose(result.cam_from_world)
        assert isinstance(result.loss, float) and result.loss >= 0.0 and result.loss == result.loss
        assert result.candidate_centers.ndim == 2 and result.candidate_centers.shape[1] == 3
        assert result.candidate_losses.shape == (result.candidate_centers.shape[0],)
        assert isinstance(result.diagnostics, dict)

    def test_keeps_the_given_rotation(self, searcher, plane_case, scene, mock_renderer):
        result = searcher.search(plane_case.problem, scene, mock_renderer)
        R = result.cam_from_world[:3, :3].double()
        assert torch.allclose(R, plane_case.problem.query_rotation.double(), atol=1e-6)

    def test_recovers_center_with_exact_rotation_and_anchor(self, searcher, plane_case, scene, mock_renderer):
        result = searcher.search(plane_case.problem, scene, mock_renderer)
        error = float((camera_center(result.cam_from_world.double()) - camera_center(plane_case.gt_cam_from_world)).norm())
        assert error < self.center_tolerance * plane_case.gt_distance, (
            f"centre error {error:.4f} for a true distance {plane_case.gt_distance:.4f}"
        )

    def test_loss_is_comparable_across_candidates(self, searcher, plane_case, scene, mock_renderer):
        """A candidate with a wrong rotation ends with a higher loss than the exact one."""
        wrong = plane_search_problem(mock_renderer, rotation_error_deg=12.0)
        good = searcher.search(plane_case.problem, scene, mock_renderer).loss
        bad = searcher.search(wrong.problem, scene, mock_renderer).loss
        assert good < bad

    def test_no_crash_when_most_candidates_see_empty_space(self, searcher, scene):
        renderer = MockRenderer(extent=1.5)  # the map ends close to the anchor
        case = plane_search_problem(renderer)
        result = searcher.search(case.problem, scene, renderer)
        assert is_rigid_pose(result.cam_from_world)
        assert result.loss == result.loss

    def test_center_lies_on_the_search_line(self, searcher, plane_case, scene, mock_renderer):
        """The centre is P - d v for some d > 0 along a direction of the query's rotation frame (behind P)."""
        result = searcher.search(plane_case.problem, scene, mock_renderer)
        problem = plane_case.problem
        offset = camera_center(result.cam_from_world.double()) - problem.anchor_world.double()  # [3]
        in_camera = problem.query_rotation.double() @ offset
        assert in_camera[2] < 0, "the camera must be behind the anchor along its optical axis"

    def test_pose_check_is_none_or_explains_its_own_best_pose(self, searcher, plane_case, scene, mock_renderer):
        """``pose_check`` (pipeline.refine_check_chi2) returns None or a PoseCheck whose best pose is
        rigid and scores chi2 0, and which pulls back no pose it accepts."""
        check = searcher.pose_check(plane_case.problem.query, plane_case.problem.camera, plane_case.gt_cam_from_world,
                                    scene, mock_renderer)
        if check is None:
            return
        assert is_rigid_pose(check.best)
        assert check.chi2(check.best) == pytest.approx(0.0, abs=1e-6)
        pose, kept, _ = check.pull_back(check.best, 16.8)
        assert kept == 1.0 and torch.allclose(pose, check.best)
