"""The Laplacian refiner (each mask) against the Refiner contract suite."""

import pytest

from lsgsfw.testing.contracts.refiner import RefinerContractSuite
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner


class TestLaplacianMaskContract(RefinerContractSuite):
    @pytest.fixture
    def refiner(self):
        return LaplacianRefiner(LaplacianRefinerConfig(iterations=100))


class TestFullImageContract(RefinerContractSuite):
    @pytest.fixture
    def refiner(self):
        return LaplacianRefiner(LaplacianRefinerConfig(iterations=100, mask="none"))


class TestAuthorsVarianceContract(RefinerContractSuite):
    @pytest.fixture
    def refiner(self):
        return LaplacianRefiner(LaplacianRefinerConfig(iterations=100, mask="authors_variance"))


class TestPyramidContract(RefinerContractSuite):
    @pytest.fixture
    def refiner(self):
        return LaplacianRefiner(LaplacianRefinerConfig(iterations=100, pyramid_levels=2))
