"""COLMAP sparse models: text <-> binary round trips, the byte layout, folder detection, errors."""

from __future__ import annotations

import re
import struct

import numpy as np
import pytest
import torch

from lsgsfw.geometry import camera_center, quat_to_rotmat
from lsgsfw.io.colmap import (
    ColmapCamera,
    ColmapImage,
    ColmapPoint3D,
    detect_model_format,
    find_model_dir,
    pinhole_camera,
    read_cameras_binary,
    read_images_binary,
    read_images_text,
    read_model,
    read_points3D_binary,
    write_images_text,
    write_model,
)
from lsgsfw.io.errors import FormatError

MODEL_PARAMS = {
    "SIMPLE_PINHOLE": [500.0, 320.0, 240.0],
    "PINHOLE": [500.0, 510.0, 320.0, 240.0],
    "SIMPLE_RADIAL": [500.0, 320.0, 240.0, -0.05],
    "RADIAL": [500.0, 320.0, 240.0, -0.05, 0.01],
    "OPENCV": [500.0, 510.0, 320.0, 240.0, -0.05, 0.01, 0.001, -0.002],
}


def random_model(seed: int = 0):
    rng = np.random.default_rng(seed)
    cameras = {
        i + 1: ColmapCamera(i + 1, model, 640, 480, np.array(params) * (1 + 0.01 * i))
        for i, (model, params) in enumerate(MODEL_PARAMS.items())
    }
    images = {}
    for image_id in (1, 2, 5, 9):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        num = int(rng.integers(0, 6)) if image_id != 5 else 0  # image 5 has no 2D points
        ids = rng.integers(1, 20, size=num)
        ids[::2] = -1
        images[image_id] = ColmapImage(
            image_id, q * np.sign(q[0]), rng.normal(size=3), int(rng.integers(1, 6)), f"seq/img_{image_id:03d}.jpg",
            rng.uniform(0, 640, size=(num, 2)), ids,
        )
    points = {}
    for point_id in (1, 3, 17):
        length = 0 if point_id == 3 else int(rng.integers(1, 5))
        points[point_id] = ColmapPoint3D(
            point_id, rng.normal(size=3), rng.integers(0, 256, size=3).astype(np.uint8), float(rng.uniform(0, 2)),
            rng.integers(1, 10, size=length).astype(np.int32), rng.integers(0, 100, size=length).astype(np.int32),
        )
    return cameras, images, points


@pytest.mark.parametrize("ext", [".bin", ".txt"])
def test_round_trip(tmp_path, ext):
    model = random_model()
    write_model(tmp_path, *model, ext=ext)
    assert detect_model_format(tmp_path) == ext
    assert read_model(tmp_path) == model


def test_text_binary_text(tmp_path):
    model = random_model(seed=3)
    write_model(tmp_path / "txt", *model, ext=".txt")
    write_model(tmp_path / "bin", *read_model(tmp_path / "txt"), ext=".bin")
    write_model(tmp_path / "txt2", *read_model(tmp_path / "bin"), ext=".txt")
    assert read_model(tmp_path / "txt2") == model
    for name in ("cameras.txt", "images.txt", "points3D.txt"):
        assert (tmp_path / "txt" / name).read_text() == (tmp_path / "txt2" / name).read_text()


def test_binary_byte_layout(tmp_path):
    """Bytes packed by hand after COLMAP's spec (not by our writer) read back as expected."""
    cam = struct.pack("<Q", 1) + struct.pack("<iiQQ", 7, 4, 640, 480) + struct.pack("<8d", 1, 2, 3, 4, 5, 6, 7, 8)
    (tmp_path / "cameras.bin").write_bytes(cam)
    image = (
        struct.pack("<Q", 1) + struct.pack("<I7dI", 3, 1, 0, 0, 0, 0.5, 0.25, 2, 7) + b"a b.png\x00"
        + struct.pack("<Q", 2) + struct.pack("<ddq", 1.5, 2.5, -1) + struct.pack("<ddq", 3.5, 4.5, 12)
    )
    (tmp_path / "images.bin").write_bytes(image)
    point = struct.pack("<Q", 1) + struct.pack("<Q3d3BdQ", 12, 1, 2, 3, 10, 20, 30, 0.5, 1) + struct.pack("<ii", 3, 1)
    (tmp_path / "points3D.bin").write_bytes(point)
    cameras, images, points = read_model(tmp_path)
    assert cameras[7].model == "OPENCV" and cameras[7].params.tolist() == [1, 2, 3, 4, 5, 6, 7, 8]
    assert images[3].name == "a b.png" and images[3].camera_id == 7
    np.testing.assert_array_equal(images[3].xys, [[1.5, 2.5], [3.5, 4.5]])
    np.testing.assert_array_equal(images[3].point3D_ids, [-1, 12])
    assert points[12].rgb.tolist() == [10, 20, 30] and points[12].image_ids.tolist() == [3]
    # our writer produces the same bytes
    write_model(tmp_path / "again", cameras, images, points)
    for name in ("cameras.bin", "images.bin", "points3D.bin"):
        assert (tmp_path / "again" / name).read_bytes() == (tmp_path / name).read_bytes()


# 90 deg about x, as COLMAP writes it (QW QX QY QZ): world +y is the camera's +z (forward)
IMAGES_TXT_90_ABOUT_X = (
    "7 0.7071067811865476 0.7071067811865476 0.0 0.0 1.5 -2.0 3.0 4 img a.png\n"
    "10.5 20.5 -1 30.5 40.5 12\n"
)
ROTATION_90_ABOUT_X = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]], dtype=torch.float64)


def test_images_text_hand_written_line_reads_as_wxyz(tmp_path):
    """A line written by hand after COLMAP's spec (not by our writer): the quaternion is w first."""
    (tmp_path / "images.txt").write_text("# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n" + IMAGES_TXT_90_ABOUT_X)
    image = read_images_text(tmp_path / "images.txt")[7]
    assert (image.camera_id, image.name) == (4, "img a.png")
    pose = image.cam_from_world()
    torch.testing.assert_close(pose[:3, :3], ROTATION_90_ABOUT_X, rtol=0.0, atol=1e-12)
    torch.testing.assert_close(pose[:3, 3], torch.tensor([1.5, -2.0, 3.0], dtype=torch.float64))
    np.testing.assert_array_equal(image.point3D_ids, [-1, 12])


def test_images_text_writer_produces_the_hand_written_lines(tmp_path):
    half = np.sqrt(0.5)
    image = ColmapImage(7, np.array([half, half, 0.0, 0.0]), np.array([1.5, -2.0, 3.0]), 4, "img a.png",
                        np.array([[10.5, 20.5], [30.5, 40.5]]), np.array([-1, 12]))
    write_images_text(tmp_path / "images.txt", {7: image})
    data_lines = [line for line in (tmp_path / "images.txt").read_text().splitlines(keepends=True) if not line.startswith("#")]
    assert "".join(data_lines) == IMAGES_TXT_90_ABOUT_X


def test_cam_from_world():
    q = np.array([0.9, 0.1, -0.3, 0.2])
    q /= np.linalg.norm(q)
    image = ColmapImage(1, q, np.array([1.0, 2.0, 3.0]), 1, "x.png")
    pose = image.cam_from_world()
    assert pose.dtype == torch.float64 and pose.shape == (4, 4)
    R = quat_to_rotmat(torch.tensor(q))
    torch.testing.assert_close(pose[:3, :3], R)
    # the camera centre -R^T t maps to the camera origin
    centre = camera_center(pose)
    torch.testing.assert_close(pose[:3, :3] @ centre + pose[:3, 3], torch.zeros(3, dtype=torch.float64))


def test_pinhole_camera():
    cam = pinhole_camera(ColmapCamera(1, "SIMPLE_PINHOLE", 640, 480, np.array([500.0, 321.0, 239.0])))
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (640, 480, 500, 500, 321, 239)
    cam = pinhole_camera(ColmapCamera(1, "PINHOLE", 640, 480, np.array([500.0, 510.0, 321.0, 239.0])))
    assert (cam.fx, cam.fy) == (500, 510)
    # a distorted model with zero distortion is a pinhole camera
    cam = pinhole_camera(ColmapCamera(1, "OPENCV", 640, 480, np.array([500.0, 510.0, 321.0, 239.0, 0, 0, 0, 0])))
    assert (cam.fx, cam.cy) == (500, 239)


@pytest.mark.parametrize("model", ["SIMPLE_RADIAL", "RADIAL", "OPENCV"])
def test_pinhole_camera_refuses_distortion(tmp_path, model):
    write_model(tmp_path, {1: ColmapCamera(1, model, 640, 480, np.array(MODEL_PARAMS[model]))}, {}, {}, ext=".txt")
    cameras, _, _ = read_model(tmp_path)
    with pytest.raises(FormatError, match="distortion") as info:
        pinhole_camera(cameras[1])
    assert "cameras.txt" in str(info.value)


def test_unsupported_model_text(tmp_path):
    (tmp_path / "cameras.txt").write_text("# c\n1 OPENCV_FISHEYE 640 480 500 500 320 240 0 0 0 0\n")
    (tmp_path / "images.txt").write_text("")
    with pytest.raises(FormatError) as info:
        read_model(tmp_path)
    assert "OPENCV_FISHEYE" in str(info.value) and "cameras.txt" in str(info.value)


def test_unsupported_model_binary(tmp_path):
    data = struct.pack("<Q", 1) + struct.pack("<iiQQ", 1, 6, 640, 480) + struct.pack("<12d", *range(12))
    (tmp_path / "cameras.bin").write_bytes(data)
    with pytest.raises(FormatError) as info:
        read_cameras_binary(tmp_path / "cameras.bin")
    assert "FULL_OPENCV" in str(info.value) and "cameras.bin" in str(info.value)


def test_wrong_param_count(tmp_path):
    (tmp_path / "cameras.txt").write_text("1 PINHOLE 640 480 500 500 320\n")
    (tmp_path / "images.txt").write_text("")
    with pytest.raises(FormatError, match="3 params, expected 4"):
        read_model(tmp_path)


@pytest.mark.parametrize("line", ["1 PINHOLE 640 480 0 500 320 240", "1 SIMPLE_RADIAL 640 480 -300 320 240 0.01",
                                  "1 PINHOLE 640 480 500 nan 320 240", "1 OPENCV 640 480 500 500 320 240 inf 0 0 0",
                                  "1 PINHOLE 0 480 500 500 320 240"])
def test_camera_values_that_cannot_be_a_camera(tmp_path, line):
    (tmp_path / "cameras.txt").write_text(line + "\n")
    (tmp_path / "images.txt").write_text("")
    with pytest.raises(FormatError, match="cameras.txt.*camera 1 .*needs a positive size, finite params and focal lengths > 0"):
        read_model(tmp_path)


@pytest.mark.parametrize("name", ["cameras.bin", "images.bin", "points3D.bin"])
def test_truncated_binary(tmp_path, name):
    write_model(tmp_path, *random_model(), ext=".bin")
    data = (tmp_path / name).read_bytes()
    (tmp_path / name).write_bytes(data[:-5])
    reader = {"cameras.bin": read_cameras_binary, "images.bin": read_images_binary, "points3D.bin": read_points3D_binary}[name]
    with pytest.raises(FormatError, match="truncated") as info:
        reader(tmp_path / name)
    assert name in str(info.value)


def test_malformed_text_line(tmp_path):
    write_model(tmp_path, *random_model(), ext=".txt")
    (tmp_path / "points3D.txt").write_text("1 0.5 0.5 zero 1 2 3 0.1\n")
    with pytest.raises(FormatError, match="points3D.txt: line 1"):
        read_model(tmp_path)


def test_image_with_unknown_camera(tmp_path):
    cameras, images, points = random_model()
    images[1].camera_id = 99
    write_model(tmp_path, cameras, images, points, ext=".txt")
    with pytest.raises(FormatError, match="camera 99"):
        read_model(tmp_path)


@pytest.mark.parametrize("ext", [".bin", ".txt"])
@pytest.mark.parametrize("field, value", [("qvec", [0.0, 0.0, 0.0, 0.0]), ("qvec", [float("nan"), 0.0, 0.0, 1.0]),
                                          ("tvec", [0.0, float("inf"), 0.0])])
def test_image_with_a_pose_that_is_not_a_pose(tmp_path, ext, field, value):
    cameras, images, points = random_model()
    setattr(images[2], field, np.array(value))
    write_model(tmp_path, cameras, images, points, ext=ext)
    with pytest.raises(FormatError, match=f"images{re.escape(ext)}.*'seq/img_002.jpg' has a pose that is not finite or a zero quaternion"):
        read_model(tmp_path)


@pytest.mark.parametrize("ext", [".bin", ".txt"])
def test_empty_model_files(tmp_path, ext):
    write_model(tmp_path, {}, {}, {}, ext=ext)
    assert read_model(tmp_path) == ({}, {}, {})


def test_points3D_optional(tmp_path):
    cameras, images, _ = random_model()
    write_model(tmp_path, cameras, images, {}, ext=".bin")
    (tmp_path / "points3D.bin").unlink()
    assert read_model(tmp_path) == (cameras, images, {})


@pytest.mark.parametrize("layout", ["sparse/0", "sparse", "."])
@pytest.mark.parametrize("ext", [".bin", ".txt"])
def test_find_model_dir(tmp_path, layout, ext):
    write_model(tmp_path / layout, *random_model(), ext=ext)
    found = find_model_dir(tmp_path)
    assert found.resolve() == (tmp_path / layout).resolve()
    assert detect_model_format(found) == ext


def test_find_model_dir_missing(tmp_path):
    (tmp_path / "sparse").mkdir()
    with pytest.raises(FileNotFoundError, match="sparse"):
        find_model_dir(tmp_path)
    with pytest.raises(FormatError, match="no COLMAP model"):
        detect_model_format(tmp_path / "sparse")
