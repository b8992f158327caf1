"""Contract tests of the dataset kind; subclass and provide a ``dataset`` fixture.

```python
class TestMyFormat(DatasetContractSuite):
    @pytest.fixture(scope="class")
    @classmethod
    def capture(cls):
        return tiny_capture()  # frames and map to write in your format

    @pytest.fixture(scope="class")
    @classmethod
    def dataset(cls, capture, tmp_path_factory):
        root = write_my_format(tmp_path_factory.mktemp("capture"), capture)
        return get_registry().create("dataset", OmegaConf.create({"name": "my_format", "root": str(root)}))
```

Every suite checks what a run relies on: database views with rigid ``cam_from_world`` poses,
unique names, pinhole cameras whose size is the size of the loaded image (float32 ``[H, W, 3]``
in [0, 1]), JSON metadata, an activated map that lies in front of the database cameras (an
OpenGL-axes pose puts it behind them) and, with ``paper_split``, the paper's split. When the
``capture`` fixture returns the :class:`TinyCapture` the files were written from, the loaded
names, poses, intrinsics, images and map are compared with it: a transposed rotation, a flipped
axis, an inverted pose or a K that does not follow a resize fails there.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from ..mock_renderer import MockRenderer
from ..scenes import ground_grid_scene, tiny_camera
from ._common import is_rigid_pose
from ...data.dataset import Dataset
from ...geometry import look_at
from ...types import Camera, GaussianScene, View

CAPTURE_ORDER = (5, 0, 3, 1, 6, 2, 4)  # frames are written out of name order: loaders must sort


@dataclass
class TinyCapture:
    """The content of a tiny dataset folder: frames (name, camera, pose, image) and the map.

    The map is a ground grid on z = 0 and the images are renders of the mock renderer's textured
    plane z = 0, taken from oblique poses that differ in position and heading.
    """

    names: list[str]  # file names, e.g. frame_03.png, in writing order (not sorted)
    cameras: list[Camera]
    cam_from_world: list[torch.Tensor]  # [4, 4] float64 each
    images: list[torch.Tensor]  # [H, W, 3] float32 in [0, 1] each
    scene: GaussianScene

    def frame(self, name: str) -> int:
        return self.names.index(name)


def tiny_capture(size: tuple[int, int] = (40, 30)) -> TinyCapture:
    """Seven frames (``frame_00.png`` .. ``frame_06.png``) over the ground grid; see :class:`TinyCapture`."""
    renderer = MockRenderer()
    camera = tiny_camera(*size, fov_deg=60.0)
    names, cameras, poses, images = [], [], [], []
    for index in CAPTURE_ORDER:
        center = torch.tensor([0.4 * index - 1.2, -1.0 + 0.1 * index, 3.0], dtype=torch.float64)
        target = torch.tensor([0.3 * index - 0.9, 0.2, 0.0], dtype=torch.float64)
        pose = look_at(center, target)  # [4, 4]
        with torch.no_grad():
            image = renderer.render(None, camera, pose).rgb.float()  # [H, W, 3]
        names.append(f"frame_{index:02d}.png")
        cameras.append(camera)
        poses.append(pose)
        images.append(image)
    return TinyCapture(names, cameras, poses, images, ground_grid_scene(size=16, spacing=0.3))


def visible_fraction(scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor) -> float:
    """Share of the Gaussian means in front of the camera whose projection falls inside the image."""
    pose = cam_from_world.double()
    points = scene.means.double() @ pose[:3, :3].T + pose[:3, 3]  # [N, 3] camera coordinates
    z = points[:, 2]
    pixels = points @ camera.K.double().T  # [N, 3]
    x, y = pixels[:, 0] / z.clamp_min(1e-9), pixels[:, 1] / z.clamp_min(1e-9)
    inside = (z > 0) & (x >= 0) & (x < camera.width) & (y >= 0) & (y < camera.height)
    return float(inside.double().mean())


class DatasetContractSuite:
    """What a run needs from a dataset; the round trip against ``capture`` when it is given."""

    paper_split: bool = True  # names sorted, every query_every-th (offset query_offset) is a query
    query_every: int = 3
    query_offset: int = 0
    max_images_checked: int = 8  # images loaded by the generic checks (all of them in the round trip)
    image_tolerance: float = 1.0 / 255 + 1e-6  # 8-bit files
    pose_tolerance: float = 1e-6
    min_visible_fraction: float = 0.01  # of the map, seen by the median database camera

    @pytest.fixture(scope="class")
    @classmethod
    def capture(cls) -> TinyCapture | None:
        """The :class:`TinyCapture` the dataset was written from; None skips the round-trip tests."""
        return None

    def frame_name(self, view: View) -> str:
        """The capture's name of a loaded view (default: the file name of ``view.name``)."""
        return Path(view.name).name

    @staticmethod
    def _views(dataset: Dataset) -> list[View]:
        return dataset.database + dataset.queries

    def _require_capture(self, capture: TinyCapture | None) -> TinyCapture:
        if capture is None:
            pytest.skip(f"{type(self).__name__} gives no capture: the round trip is not checked")
        return capture

    # -- what a run relies on ------------------------------------------------------------------

    def test_is_a_dataset_with_database_views(self, dataset):
        assert isinstance(dataset, Dataset)
        assert isinstance(dataset.name, str) and dataset.name
        assert dataset.database, "a dataset needs database views (the reference images)"
        assert all(isinstance(view, View) and isinstance(view.name, str) for view in self._views(dataset))

    def test_view_names_are_unique_and_found(self, dataset):
        names = [view.name for view in self._views(dataset)]
        assert len(names) == len(set(names)), "a view name is used twice (or a query is also in the database)"
        for view in self._views(dataset):
            assert dataset.view(view.name) is view

    def test_poses_are_rigid(self, dataset):
        for view in dataset.database:
            pose = view.cam_from_world
            assert isinstance(pose, torch.Tensor) and pose.shape == (4, 4) and pose.dtype.is_floating_point, view.name
            assert is_rigid_pose(pose), f"{view.name}: cam_from_world is not a rigid transform"
        for view in dataset.queries:  # ground truth for evaluation, or None
            assert view.cam_from_world is None or is_rigid_pose(view.cam_from_world), view.name

    def test_cameras_are_pinhole_with_the_centre_inside(self, dataset):
        for view in self._views(dataset):
            cam = view.camera
            assert isinstance(cam, Camera) and cam.width > 0 and cam.height > 0
            assert cam.fx > 0 and cam.fy > 0, f"{view.name}: focal lengths must be positive"
            assert 0 < cam.cx < cam.width and 0 < cam.cy < cam.height, f"{view.name}: principal point outside the image"
            assert float(cam.K[0, 1]) == 0 and cam.K[2].tolist() == [0.0, 0.0, 1.0], f"{view.name}: K is not pinhole"

    def test_images_load_at_the_camera_size(self, dataset):
        for view in self._views(dataset)[: self.max_images_checked]:
            image = view.load_image()
            assert isinstance(image, torch.Tensor) and image.dtype == torch.float32, view.name
            assert image.shape == (view.camera.height, view.camera.width, 3), f"{view.name}: image does not match its camera"
            assert float(image.min()) >= 0.0 and float(image.max()) <= 1.0, view.name

    def test_metadata_is_json(self, dataset):
        json.dumps(dataset.metadata)
        for view in self._views(dataset):
            json.dumps(view.metadata)  # written into results.jsonl

    def test_map_loads_activated_and_cached(self, dataset):
        assert Path(dataset.map_path).is_file()
        scene = dataset.load_scene()
        assert isinstance(scene, GaussianScene) and len(scene) > 0
        assert torch.allclose(scene.quats.double().norm(dim=-1), torch.ones(len(scene), dtype=torch.float64), atol=1e-4)
        assert bool((scene.scales > 0).all()) and bool(((scene.opacities >= 0) & (scene.opacities <= 1)).all())
        assert dataset.load_scene() is scene

    def test_map_is_in_front_of_the_database_cameras(self, dataset):
        scene = dataset.load_scene()
        fractions = sorted(visible_fraction(scene, view.camera, view.cam_from_world) for view in dataset.database)
        median = fractions[len(fractions) // 2]
        assert median >= self.min_visible_fraction, (
            f"the median database camera sees {100 * median:.2f} % of the map: poses in another frame or with "
            "OpenGL axes (camera looking along -z)?"
        )

    def test_paper_split(self, dataset):
        if not self.paper_split:
            pytest.skip(f"{type(self).__name__}.paper_split is False")
        names = sorted(view.name for view in self._views(dataset))
        expected = [name for i, name in enumerate(names) if i % self.query_every == self.query_offset]
        assert [view.name for view in dataset.queries] == expected
        assert sorted(view.name for view in dataset.database) == sorted(set(names) - set(expected))

    # -- round trip against the capture ---------------------------------------------------------

    def test_round_trip_names(self, dataset, capture):
        capture = self._require_capture(capture)
        assert sorted(self.frame_name(view) for view in self._views(dataset)) == sorted(capture.names)

    def test_round_trip_poses(self, dataset, capture):
        capture = self._require_capture(capture)
        for view in self._views(dataset):
            expected = capture.cam_from_world[capture.frame(self.frame_name(view))]
            assert view.cam_from_world is not None, f"{view.name}: the capture has its pose"
            torch.testing.assert_close(view.cam_from_world.double(), expected, atol=self.pose_tolerance, rtol=0)

    def test_round_trip_cameras(self, dataset, capture):
        capture = self._require_capture(capture)
        for view in self._views(dataset):
            expected = capture.cameras[capture.frame(self.frame_name(view))]
            assert (view.camera.width, view.camera.height) == (expected.width, expected.height), view.name
            torch.testing.assert_close(view.camera.K.double(), expected.K.double(), atol=1e-6, rtol=0)

    def test_round_trip_images(self, dataset, capture):
        capture = self._require_capture(capture)
        for view in self._views(dataset):
            expected = capture.images[capture.frame(self.frame_name(view))]
            torch.testing.assert_close(view.load_image(), expected, atol=self.image_tolerance, rtol=0)

    def test_round_trip_map(self, dataset, capture):
        capture = self._require_capture(capture)
        scene = dataset.load_scene()
        assert len(scene) == len(capture.scene)
        torch.testing.assert_close(scene.means.double(), capture.scene.means.double(), atol=1e-5, rtol=0)
