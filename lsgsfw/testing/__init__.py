"""Testing kit for plugin authors: a mock renderer, tiny scenes and contract test suites.

Contract suites live in :mod:`lsgsfw.testing.contracts`; subclass one in your plugin's tests and
provide the component through the fixture it names (as Hydra's ``LauncherTestSuite``).
"""

from .mock_renderer import MockRenderer, plane_texture
from .scenes import front_pose, ground_grid_scene, nadir_pose, random_scene, random_views, tiny_camera

__all__ = ["MockRenderer", "plane_texture", "front_pose", "ground_grid_scene", "nadir_pose", "random_scene", "random_views", "tiny_camera"]
