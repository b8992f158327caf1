"""Tests of the example plugin, including lsgsfw's RelPose contract suite."""

import pytest
import torch

from lsgsfw.plugin import create_plugin_system
from lsgsfw.testing import MockRenderer, nadir_pose, tiny_camera
from lsgsfw.testing.contracts.relpose import RelPoseContractSuite
from lsgsfw_example_plugin.relpose import ReferenceRotationRelPose


class TestReferenceRotationContract(RelPoseContractSuite):
    # A baseline that never estimates a rotation: the suite's accuracy checks (known rotations
    # recovered) do not apply; its own identity/centre behaviour is tested below.
    checks_accuracy = False

    @pytest.fixture
    def relpose(self):
        return ReferenceRotationRelPose(downscale=2)


def test_registered_through_entry_point():
    system = create_plugin_system(store_in_hydra=False)
    entry = system.registry.get("relpose", "reference_rotation")
    assert entry.distribution == "lsgsfw-example-plugin"


def test_confidence_drops_for_a_different_view():
    camera = tiny_camera(64, 48)
    renderer = MockRenderer()
    near = renderer.render(None, camera, nadir_pose(3.0)).rgb.float()
    same = ReferenceRotationRelPose().estimate(near, camera, near, camera)
    other = renderer.render(None, camera, nadir_pose(3.0, x=5.0, y=-4.0)).rgb.float()
    moved = ReferenceRotationRelPose().estimate(near, camera, other, camera)
    assert same.confidence == pytest.approx(1.0, abs=1e-5)
    assert moved.confidence < same.confidence
    assert torch.equal(same.query_from_ref, torch.eye(4, dtype=torch.float64))
