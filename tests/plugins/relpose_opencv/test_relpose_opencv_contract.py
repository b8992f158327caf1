"""relpose_opencv passes the RelPose contract suite, accuracy checks included."""

import pytest

from lsgsfw.testing.contracts.relpose import RelPoseContractSuite
from lsgsfw_plugins.relpose_opencv.config import OpenCVRelPoseConfig
from lsgsfw_plugins.relpose_opencv.relpose import OpenCVRelPose


class TestOpenCVRelPoseContract(RelPoseContractSuite):
    checks_accuracy = True

    @pytest.fixture
    def relpose(self):
        return OpenCVRelPose(OpenCVRelPoseConfig())
