"""TorchRenderer and the mock renderer against the Renderer contract suite."""

import pytest

from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.renderer import RendererContractSuite
from lsgsfw_plugins.renderer_torch import TorchRenderer


class TestTorchRendererContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return TorchRenderer()


class TestAntialiasedTorchRendererContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return TorchRenderer({"antialiased": True, "tile_size": 16})


class TestMockRendererContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return MockRenderer()
