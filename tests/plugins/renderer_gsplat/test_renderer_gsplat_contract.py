"""renderer=gsplat on its CPU check path against the Renderer contract suite (classic and antialiased)."""

import pytest

from lsgsfw.testing.contracts.renderer import RendererContractSuite
from gsplat_test_support import requires_gsplat

pytestmark = requires_gsplat


class TestGsplatRendererContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

        return GsplatRenderer({"backend": "torch_reference"})


class TestAntialiasedGsplatRendererContract(RendererContractSuite):
    @pytest.fixture
    def renderer(self):
        from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

        return GsplatRenderer({"backend": "torch_reference", "antialiased": True, "tile_size": 8})
