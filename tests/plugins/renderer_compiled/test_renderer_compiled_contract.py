"""CompiledRenderer against the Renderer contract suite."""

import pytest

from lsgsfw.testing.contracts.renderer import RendererContractSuite
from lsgsfw_plugins.renderer_compiled import CompiledRenderer


class TestCompiledRendererContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return CompiledRenderer()


class TestAntialiasedCompiledRendererContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        return CompiledRenderer({"antialiased": True, "tile_size": 16})
