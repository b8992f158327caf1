"""Contract tests of the RelPose interface; subclass and provide a ``relpose`` fixture.

```python
class TestMyRelPose(RelPoseContractSuite):
    checks_accuracy = True  # False for a model without trained weights (random init)

    @pytest.fixture
    def relpose(self):
        return MyRelPose()
```

Image pairs are renders of the mock renderer's textured plane from nadir poses high enough
(40 units) for the texture to carry features. Every suite checks the interface's promises
(types, shapes, orthonormal rotation, unit-or-zero translation, pixels inside the images,
confidence in [0, 1], no exception on a textureless or unrelated pair). With
``checks_accuracy = True`` (the default) it also checks accuracy and the direction convention:
an identical pair gives the identity rotation and maps the query pixel onto itself, a known
pure rotation and a known rotation + translation are recovered (``query_from_ref``, not its
inverse). Components whose accuracy cannot be expected in a unit test (a network with random
weights) set ``checks_accuracy = False``; the accuracy tests are then skipped, not passed.
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch

from ..mock_renderer import MockRenderer
from ..scenes import nadir_pose, tiny_camera
from ...geometry import pose_from_rotation_center, camera_center, rotation_angle_deg, so3_exp
from ...types import Camera, RelPoseEstimate


@dataclass
class RelPosePair:
    """A query/reference pair with its ground truth (``query_from_ref`` None when unrelated)."""

    query: torch.Tensor  # [H, W, 3]
    query_camera: Camera
    query_depth: torch.Tensor  # [H, W] camera z of the plane (0 where empty)
    reference: torch.Tensor  # [H', W', 3]
    reference_camera: Camera
    query_from_ref: torch.Tensor | None  # [4, 4]


def ground_truth_ref_pixel(
    query_pixel: torch.Tensor, query_depth: torch.Tensor, query_camera: Camera, reference_camera: Camera, query_from_ref: torch.Tensor
) -> torch.Tensor:
    """``[2]`` where ``query_pixel`` ``[2]`` lands in the reference: back-projected with the query's
    depth map ``[H, W]`` (bilinear), moved by ``ref_from_query``, projected with the reference K."""
    x, y = float(query_pixel[0]), float(query_pixel[1])
    depth = bilinear(query_depth.double(), x, y)
    point_query = torch.linalg.inv(query_camera.K) @ torch.tensor([x, y, 1.0], dtype=torch.float64) * depth
    ref_from_query = torch.linalg.inv(query_from_ref.double())
    point_ref = ref_from_query[:3, :3] @ point_query + ref_from_query[:3, 3]
    projected = reference_camera.K @ point_ref
    return projected[:2] / projected[2]


def bilinear(image: torch.Tensor, x: float, y: float) -> float:
    """Value of ``image`` ``[H, W]`` at continuous pixel coordinates (centres at +0.5)."""
    height, width = image.shape
    u = min(max(x - 0.5, 0.0), width - 1.0)
    v = min(max(y - 0.5, 0.0), height - 1.0)
    u0, v0 = min(int(u), width - 2), min(int(v), height - 2)
    du, dv = u - u0, v - v0
    patch = image[v0 : v0 + 2, u0 : u0 + 2]
    return float((1 - dv) * ((1 - du) * patch[0, 0] + du * patch[0, 1]) + dv * ((1 - du) * patch[1, 0] + du * patch[1, 1]))


def render_pair(query_from_ref_rotvec, query_center_offset, size=(320, 240), ref_size=None, height: float = 40.0) -> RelPosePair:
    """A pair of mock-plane renders: the reference at nadir, the query rotated by
    ``so3_exp(query_from_ref_rotvec)`` (its own axes) and moved by ``query_center_offset`` (world)."""
    renderer = MockRenderer()
    query_camera = tiny_camera(*size, fov_deg=60.0)
    reference_camera = tiny_camera(*(ref_size or size), fov_deg=60.0)
    ref_from_world = nadir_pose(height)
    delta = so3_exp(torch.as_tensor(query_from_ref_rotvec, dtype=torch.float64))
    center = camera_center(ref_from_world) + torch.as_tensor(query_center_offset, dtype=torch.float64)
    query_from_world = pose_from_rotation_center(delta @ ref_from_world[:3, :3], center)
    query_render = renderer.render(None, query_camera, query_from_world)
    reference = renderer.render(None, reference_camera, ref_from_world).rgb.float()
    return RelPosePair(
        query_render.rgb.float(), query_camera, query_render.depth, reference, reference_camera,
        query_from_world @ torch.linalg.inv(ref_from_world),
    )


class RelPoseContractSuite:
    """Interface promises of a RelPose; accuracy checks unless ``checks_accuracy = False``."""

    checks_accuracy: bool = True
    identity_tolerance_deg: float = 0.5  # identical pair
    rotation_tolerance_deg: float = 1.0  # known relative poses
    center_tolerance_px: float = 3.0  # centre correspondence of the known poses (320 x 240 images)
    min_confident: float = 0.5  # identical / easy pairs must be at least this confident
    textureless_max_confidence: float = 0.1

    # -- pairs ------------------------------------------------------------------------------

    @pytest.fixture
    def textured_pair(self) -> RelPosePair:
        return render_pair([0.02, -0.03, 0.04], [3.0, 1.0, -2.0])

    @pytest.fixture
    def identical_pair(self) -> RelPosePair:
        return render_pair([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    @pytest.fixture
    def textureless_pair(self) -> RelPosePair:
        camera = tiny_camera(320, 240, fov_deg=60.0)
        grey = torch.full((240, 320, 3), 0.5)
        return RelPosePair(grey, camera, torch.full((240, 320), 40.0), grey.clone(), camera, None)

    def _require_accuracy(self) -> None:
        if not self.checks_accuracy:
            pytest.skip(f"{type(self).__name__}.checks_accuracy is False: accuracy is not checked for this component")

    @staticmethod
    def _estimate(relpose, pair: RelPosePair) -> RelPoseEstimate:
        return relpose.estimate(pair.query, pair.query_camera, pair.reference, pair.reference_camera)

    def _check_valid(self, estimate: RelPoseEstimate, pair: RelPosePair) -> None:
        assert isinstance(estimate, RelPoseEstimate)
        pose = estimate.query_from_ref
        assert isinstance(pose, torch.Tensor) and pose.shape == (4, 4) and pose.dtype.is_floating_point
        assert torch.isfinite(pose).all()
        assert torch.allclose(pose[3].double(), torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64))
        R = pose[:3, :3].double()
        assert torch.allclose(R @ R.T, torch.eye(3, dtype=torch.float64), atol=1e-5), "rotation is not orthonormal"
        assert abs(float(torch.linalg.det(R)) - 1.0) < 1e-5, "rotation is a reflection"
        t_norm = float(pose[:3, 3].double().norm())
        assert t_norm < 1e-9 or abs(t_norm - 1.0) < 1e-5, f"translation must be a unit direction or zero, |t| = {t_norm}"
        for pixel, camera in ((estimate.query_pixel, pair.query_camera), (estimate.ref_pixel, pair.reference_camera)):
            assert isinstance(pixel, torch.Tensor) and pixel.shape == (2,) and pixel.dtype.is_floating_point
            assert torch.isfinite(pixel).all()
            assert 0.0 <= float(pixel[0]) <= camera.width and 0.0 <= float(pixel[1]) <= camera.height, f"pixel {pixel.tolist()} outside the image"
        assert isinstance(estimate.confidence, float) and 0.0 <= estimate.confidence <= 1.0
        assert isinstance(estimate.diagnostics, dict)

    # -- interface promises -------------------------------------------------------------------

    def test_textured_pair_outputs_are_valid(self, relpose, textured_pair):
        self._check_valid(self._estimate(relpose, textured_pair), textured_pair)

    def test_query_pixel_is_near_the_query_centre(self, relpose, textured_pair):
        estimate = self._estimate(relpose, textured_pair)
        center = torch.tensor([textured_pair.query_camera.width / 2, textured_pair.query_camera.height / 2], dtype=torch.float64)
        assert float((estimate.query_pixel.double() - center).norm()) <= 0.25 * min(textured_pair.query_camera.width, textured_pair.query_camera.height)

    def test_identical_pair_outputs_are_valid(self, relpose, identical_pair):
        self._check_valid(self._estimate(relpose, identical_pair), identical_pair)

    def test_textureless_pair_has_low_confidence_and_no_crash(self, relpose, textureless_pair):
        estimate = self._estimate(relpose, textureless_pair)
        self._check_valid(estimate, textureless_pair)
        assert estimate.confidence <= self.textureless_max_confidence

    def test_unrelated_pair_does_not_crash(self, relpose, textured_pair):
        noise = torch.rand(240, 320, 3, generator=torch.Generator().manual_seed(0))
        pair = RelPosePair(noise, textured_pair.query_camera, textured_pair.query_depth, textured_pair.reference, textured_pair.reference_camera, None)
        self._check_valid(self._estimate(relpose, pair), pair)

    def test_different_image_sizes(self, relpose):
        pair = render_pair([0.0, 0.02, 0.0], [1.0, 0.0, 0.0], size=(320, 240), ref_size=(256, 200))
        self._check_valid(self._estimate(relpose, pair), pair)

    def test_does_not_modify_its_inputs(self, relpose, textured_pair):
        query, reference = textured_pair.query.clone(), textured_pair.reference.clone()
        self._estimate(relpose, textured_pair)
        assert torch.equal(query, textured_pair.query) and torch.equal(reference, textured_pair.reference)

    # -- accuracy (checks_accuracy) -----------------------------------------------------------

    def test_identical_pair_gives_identity_rotation(self, relpose, identical_pair):
        self._require_accuracy()
        estimate = self._estimate(relpose, identical_pair)
        assert float(rotation_angle_deg(estimate.query_from_ref[:3, :3].double())) <= self.identity_tolerance_deg
        assert estimate.confidence >= self.min_confident

    def test_identical_pair_maps_the_query_pixel_onto_itself(self, relpose, identical_pair):
        self._require_accuracy()
        estimate = self._estimate(relpose, identical_pair)
        assert float((estimate.ref_pixel.double() - estimate.query_pixel.double()).norm()) <= self.center_tolerance_px

    def test_known_pure_rotation_is_recovered_with_its_direction(self, relpose):
        self._require_accuracy()
        pair = render_pair([0.03, -0.02, 0.06], [0.0, 0.0, 0.0])
        estimate = self._estimate(relpose, pair)
        R_est = estimate.query_from_ref[:3, :3].double()
        R_gt = pair.query_from_ref[:3, :3]
        assert float(rotation_angle_deg(R_est @ R_gt.T)) <= self.rotation_tolerance_deg
        # the inverse would be off by twice the angle: the direction convention is checked
        assert float(rotation_angle_deg(R_est @ R_gt)) > self.rotation_tolerance_deg
        assert estimate.confidence >= self.min_confident

    def test_known_rotation_and_translation(self, relpose, textured_pair):
        self._require_accuracy()
        estimate = self._estimate(relpose, textured_pair)
        R_gt = textured_pair.query_from_ref[:3, :3]
        assert float(rotation_angle_deg(estimate.query_from_ref[:3, :3].double() @ R_gt.T)) <= self.rotation_tolerance_deg
        expected = ground_truth_ref_pixel(
            estimate.query_pixel, textured_pair.query_depth, textured_pair.query_camera, textured_pair.reference_camera, textured_pair.query_from_ref
        )
        assert float((estimate.ref_pixel.double() - expected).norm()) <= self.center_tolerance_px
