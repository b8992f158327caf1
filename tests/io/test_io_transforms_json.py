"""NeRF transforms.json: OpenGL camera-to-world -> cam_from_world (OpenCV), intrinsics, round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from lsgsfw.geometry import camera_center, look_at
from lsgsfw.io.errors import FormatError
from lsgsfw.io.images import write_image
from lsgsfw.io.transforms_json import read_transforms_json, write_transforms_json
from lsgsfw.types import Camera, View


def _write(path, content):
    path.write_text(json.dumps(content))
    return path


def test_opengl_to_opencv_axes(tmp_path):
    # Blender/OpenGL camera at (0, 0, 4), identity rotation: it looks down -z, y is up
    c2w = np.eye(4)
    c2w[2, 3] = 4.0
    path = _write(tmp_path / "transforms.json", {"fl_x": 100, "w": 64, "h": 48, "frames": [{"file_path": "a.png", "transform_matrix": c2w.tolist()}]})
    (view,) = read_transforms_json(path)
    pose = view.cam_from_world
    assert pose.dtype == torch.float64
    to_cam = lambda p: (pose @ torch.tensor([*p, 1.0], dtype=torch.float64))[:3]
    torch.testing.assert_close(to_cam([0, 0, 0]), torch.tensor([0, 0, 4.0], dtype=torch.float64))  # in front: +z
    assert to_cam([1, 0, 0])[0] > 0  # world +x is image right
    assert to_cam([0, 1, 0])[1] < 0  # world +y (camera up) is image up: OpenCV y is down
    torch.testing.assert_close(camera_center(pose), torch.tensor([0, 0, 4.0], dtype=torch.float64))
    cam = view.camera
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (64, 48, 100, 100, 32, 24)


def test_camera_angle_x_and_size_from_image(tmp_path):
    (tmp_path / "train").mkdir()
    write_image(tmp_path / "train" / "r_0.png", torch.full((30, 40, 3), 0.5))
    angle = 0.6911112070083618  # the Blender scenes' value
    path = _write(tmp_path / "transforms_train.json", {
        "camera_angle_x": angle,
        "frames": [{"file_path": "./train/r_0", "rotation": 0.0, "transform_matrix": np.eye(4).tolist()}],
    })
    (view,) = read_transforms_json(path)
    assert (view.camera.width, view.camera.height) == (40, 30)
    assert view.camera.fx == pytest.approx(20 / math.tan(angle / 2))
    assert view.camera.fy == view.camera.fx
    assert view.name == "./train/r_0"
    assert view.load_image().shape == (30, 40, 3)


def test_per_frame_overrides(tmp_path):
    path = _write(tmp_path / "transforms.json", {
        "fl_x": 100, "fl_y": 110, "cx": 30, "cy": 20, "w": 64, "h": 48,
        "frames": [
            {"file_path": "a.png", "transform_matrix": np.eye(4).tolist()},
            {"file_path": "b.png", "transform_matrix": np.eye(4).tolist(), "fl_x": 200, "w": 128, "h": 96},
        ],
    })
    a, b = read_transforms_json(path)
    assert (a.camera.fx, a.camera.fy, a.camera.width) == (100, 110, 64)
    assert (b.camera.fx, b.camera.fy, b.camera.cx, b.camera.width, b.camera.height) == (200, 110, 30, 128, 96)


def _views() -> list[View]:
    poses = [
        look_at(torch.tensor([3.0, -2.0, 1.5]), torch.zeros(3)),
        look_at(torch.tensor([-1.0, 4.0, 2.0]), torch.tensor([0.5, 0.0, 0.0])),
        look_at(torch.tensor([0.0, 0.5, 5.0]), torch.zeros(3), up=torch.tensor([0.0, 1.0, 0.0])),
    ]
    cameras = [Camera.from_fxfycxcy(64, 48, 50, 52, 31.5, 24.5)] * 2 + [Camera.from_fxfycxcy(32, 24, 25, 26, 16, 12)]
    return [View(f"images/{i}.png", cam, pose) for i, (cam, pose) in enumerate(zip(cameras, poses))]


def test_round_trip(tmp_path):
    views = _views()
    write_transforms_json(tmp_path / "transforms.json", views)
    content = json.loads((tmp_path / "transforms.json").read_text())
    assert "fl_x" not in content and content["frames"][2]["w"] == 32  # intrinsics differ: per frame
    loaded = read_transforms_json(tmp_path / "transforms.json")
    assert [v.name for v in loaded] == [v.name for v in views]
    for got, want in zip(loaded, views):
        torch.testing.assert_close(got.cam_from_world, want.cam_from_world)
        torch.testing.assert_close(got.camera.K, want.camera.K)
        assert (got.camera.width, got.camera.height) == (want.camera.width, want.camera.height)
    # shared intrinsics are written once at the top level
    write_transforms_json(tmp_path / "shared.json", views[:2])
    content = json.loads((tmp_path / "shared.json").read_text())
    assert content["fl_x"] == 50 and "fl_x" not in content["frames"][0]
    torch.testing.assert_close(read_transforms_json(tmp_path / "shared.json")[1].cam_from_world, views[1].cam_from_world)


def test_distortion_is_undistorted(tmp_path):
    write_image(tmp_path / "a.png", torch.full((48, 64, 3), 0.25))
    path = _write(tmp_path / "transforms.json", {
        "fl_x": 60, "fl_y": 60, "cx": 32, "cy": 24, "w": 64, "h": 48, "k1": -0.2, "k2": 0.02, "p1": 0, "p2": 0,
        "frames": [{"file_path": "a.png", "transform_matrix": np.eye(4).tolist()}],
    })
    (view,) = read_transforms_json(path)
    assert view.camera.fx < 60  # alpha=0 on barrel distortion: slightly wider view
    image = view.load_image()
    assert image.shape == (48, 64, 3)
    torch.testing.assert_close(image, torch.full((48, 64, 3), 0.25), atol=2e-3, rtol=0)


@pytest.mark.parametrize(
    "content, fragment",
    [
        ({"frames": "nope"}, "no 'frames' list"),
        ({"w": 4, "h": 4, "frames": [{"file_path": "a.png"}]}, "frame 0: needs 'file_path' and 'transform_matrix'"),
        ({"fl_x": 1, "w": 4, "h": 4, "frames": [{"file_path": "a.png", "transform_matrix": [[1, 0], [0, 1]]}]}, "4x4"),
        ({"fl_x": 1, "w": 4, "h": 4, "frames": [{"file_path": "a.png", "transform_matrix": (2 * np.eye(4)).tolist()}]}, "not a rotation"),
        ({"w": 4, "h": 4, "frames": [{"file_path": "a.png", "transform_matrix": np.eye(4).tolist()}]}, "no focal length"),
        ({"fl_x": 1, "w": 4, "h": 4, "camera_model": "OPENCV_FISHEYE", "frames": [{"file_path": "a.png", "transform_matrix": np.eye(4).tolist()}]}, "OPENCV_FISHEYE"),
        ({"fl_x": 1, "frames": [{"file_path": "missing.png", "transform_matrix": np.eye(4).tolist()}]}, "missing.png"),
    ],
)
def test_malformed(tmp_path, content, fragment):
    path = _write(tmp_path / "transforms.json", content)
    with pytest.raises(FormatError) as info:
        read_transforms_json(path)
    assert "transforms.json" in str(info.value) and fragment in str(info.value)


def test_not_json(tmp_path):
    (tmp_path / "transforms.json").write_text("{not json")
    with pytest.raises(FormatError, match="not valid JSON"):
        read_transforms_json(tmp_path / "transforms.json")
