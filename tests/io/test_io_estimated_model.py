"""estimated_model/ keeps the input model's image and camera ids; COLMAP readers (ours, pycolmap) open it."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from lsgsfw.data import load_colmap_dataset_dir
from lsgsfw.eval.records import make_record
from lsgsfw.geometry import pose_from_qvec_tvec
from lsgsfw.io.colmap import ColmapCamera, read_model, write_model
from lsgsfw.io.estimated_model import ESTIMATED_MODEL_DIR, HLOC_RESULTS_FILE, InputModel, write_estimated_model
from lsgsfw.io.query_list import write_query_list

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "data"))
from colmap_layout import HEIGHT, WIDTH, make_colmap_dataset  # noqa: E402 (the tiny hand-made colmap folder)

DISTORTED = ColmapCamera(7, "OPENCV", WIDTH, HEIGHT, np.array([35.0, 36.0, 20.0, 15.0, -0.1, 0.01, 0.0, 0.0]))
PINHOLE = ColmapCamera(9, "PINHOLE", WIDTH, HEIGHT, np.array([33.0, 34.0, 19.5, 14.5]))


@pytest.fixture
def scene(tmp_path) -> Path:
    """The tiny folder with ids that are neither 1.. nor in name order, and two cameras (7, 9)."""
    root = make_colmap_dataset(tmp_path / "scene")
    model_dir = root / "sparse" / "0"
    _, images, _ = read_model(model_dir, with_points3D=False)
    renumbered = {}
    for image in images.values():
        image_id = 100 + 10 * image.image_id
        renumbered[image_id] = replace(image, image_id=image_id, camera_id=7 if image.image_id % 2 else 9)
    write_model(model_dir, {7: DISTORTED, 9: PINHOLE}, renumbered, {}, ext=".bin")
    return root


def shifted(view, dx: float) -> torch.Tensor:
    """The view's ground truth with the camera moved by ``dx`` (an 'estimate')."""
    pose = view.cam_from_world.clone().double()
    pose[0, 3] += dx
    return pose


def records_for(queries) -> list[dict]:
    return [make_record(view.name, {1: view.cam_from_world, 3: shifted(view, 0.25)}, view.cam_from_world) for view in queries]


def test_the_input_ids_and_cameras_are_kept(scene, tmp_path):
    dataset = load_colmap_dataset_dir(scene)
    model = InputModel.read(dataset.metadata["model_dir"])
    out = tmp_path / "run"
    out.mkdir()
    written = write_estimated_model(out, records_for(dataset.queries), dataset.queries, model)

    cameras, images, points = read_model(out / ESTIMATED_MODEL_DIR, with_points3D=True)
    assert not points and len(images) == len(dataset.queries) == len(written)
    for view in dataset.queries:
        (image,) = [image for image in images.values() if image.name == view.name]
        assert (image.image_id, image.camera_id) == (view.metadata["image_id"], view.metadata["camera_id"])
        assert cameras[image.camera_id] == model.cameras[image.camera_id]  # the input camera, distortion and all
        assert torch.allclose(image.cam_from_world().double(), shifted(view, 0.25), atol=1e-9)  # the final phase

    hloc = dict(line.split(" ", 1) for line in (out / HLOC_RESULTS_FILE).read_text().splitlines())
    assert set(hloc) == {view.name for view in dataset.queries}
    for view in dataset.queries:
        values = [float(v) for v in hloc[view.name].split()]
        assert torch.allclose(pose_from_qvec_tvec(values[:4], values[4:]).double(), shifted(view, 0.25), atol=1e-9)


def test_pycolmap_opens_it(scene, tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    dataset = load_colmap_dataset_dir(scene)
    out = tmp_path / "run"
    out.mkdir()
    write_estimated_model(out, records_for(dataset.queries), dataset.queries, InputModel.read(dataset.metadata["model_dir"]))
    reconstruction = pycolmap.Reconstruction(str(out / ESTIMATED_MODEL_DIR))
    assert {image.image_id for image in reconstruction.images.values()} == {v.metadata["image_id"] for v in dataset.queries}
    for image in reconstruction.images.values():
        view = dataset.view(image.name)
        assert image.camera_id == view.metadata["camera_id"]
        cam_from_world = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
        assert np.allclose(cam_from_world.matrix(), shifted(view, 0.25)[:3].numpy(), atol=1e-9)
    assert reconstruction.cameras[7].model.name == "OPENCV"


def test_queries_of_a_query_list_get_new_ids_above_the_model(scene, tmp_path):
    listed = [("frame_01.png", replace(PINHOLE, camera_id=1)), ("photo.png", replace(PINHOLE, camera_id=2))]
    from lsgsfw.io.images import write_image

    write_image(scene / "images" / "photo.png", torch.rand(HEIGHT, WIDTH, 3))
    write_query_list(scene / "queries.txt", listed)
    dataset = load_colmap_dataset_dir(scene, query_list=scene / "queries.txt")
    model = InputModel.read(dataset.metadata["model_dir"])
    out = tmp_path / "run"
    out.mkdir()
    pose = dataset.database[0].cam_from_world
    written = write_estimated_model(out, [make_record(v.name, {3: pose}) for v in dataset.queries], dataset.queries, model)
    assert [w.name for w in written] == ["frame_01.png", "photo.png"]
    assert min(w.image_id for w in written) > max(model.image_ids)
    assert len({w.image_id for w in written}) == 2 and min(w.camera_id for w in written) > max(model.cameras)
    cameras, _, _ = read_model(out / ESTIMATED_MODEL_DIR, with_points3D=False)
    for w in written:
        camera = dataset.view(w.name).camera
        assert cameras[w.camera_id].model == "PINHOLE"
        assert np.allclose(cameras[w.camera_id].params, [camera.fx, camera.fy, camera.cx, camera.cy])


def test_a_downscaled_query_is_written_with_the_camera_of_its_file(scene, tmp_path):
    """dataset.max_image_size loads a query smaller: its estimated camera is still the photo's."""
    from lsgsfw.io.images import write_image

    write_image(scene / "images" / "photo.png", torch.rand(HEIGHT, WIDTH, 3))
    write_query_list(scene / "queries.txt", [("photo.png", replace(PINHOLE, camera_id=2))])
    dataset = load_colmap_dataset_dir(scene, query_list=scene / "queries.txt", max_image_size=20)
    view = dataset.view("photo.png")
    assert (view.camera.width, view.camera.height) == (20, 15)  # localized at half size
    written = write_estimated_model(tmp_path, [make_record("photo.png", {3: dataset.database[0].cam_from_world})],
                                    dataset.queries, InputModel.read(dataset.metadata["model_dir"]))
    camera = read_model(tmp_path / ESTIMATED_MODEL_DIR, with_points3D=False)[0][written[0].camera_id]
    assert (camera.width, camera.height) == (WIDTH, HEIGHT)
    assert np.allclose(camera.params, PINHOLE.params)


def test_failed_queries_without_a_pose_are_left_out(scene, tmp_path):
    dataset = load_colmap_dataset_dir(scene)
    records = records_for(dataset.queries)
    records[0] = make_record(records[0]["name"], {}, status="failed", error="retrieval: nothing")
    written = write_estimated_model(tmp_path, records, dataset.queries, InputModel.read(dataset.metadata["model_dir"]))
    assert {w.name for w in written} == {v.name for v in dataset.queries[1:]}
