"""Small databases of mock-renderer views for the retrieval_anyloc tests."""

from omegaconf import OmegaConf

from lsgsfw.testing import MockRenderer, nadir_pose, tiny_camera
from lsgsfw.types import View
from lsgsfw_plugins.retrieval_anyloc.config import AnyLocRetrieverConfig

HEIGHT = 40.0


def make_cfg(**overrides):
    """The schema's defaults with small, fast settings, then ``overrides``."""
    fast = {"num_clusters": 8, "image_size": 160}
    return OmegaConf.merge(OmegaConf.structured(AnyLocRetrieverConfig), fast, overrides)


def grid_database(renderer: MockRenderer, nx: int = 4, ny: int = 2, spacing: float = 12.0) -> list[View]:
    """Nadir views of the mock plane on an ``nx x ny`` grid, named so that sorting walks x then y."""
    camera = tiny_camera(96, 72)
    views = []
    for i in range(nx):
        for j in range(ny):
            pose = nadir_pose(HEIGHT, x=i * spacing, y=j * spacing)
            views.append(View(f"img_{i}_{j}.png", camera, pose, image=renderer.render(None, camera, pose).rgb.float()))
    return views
