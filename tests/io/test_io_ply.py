"""Inria 3DGS PLY: round trips for every SH degree (binary and ascii) and malformed files."""

from __future__ import annotations

import math

import numpy as np
import plyfile
import pytest
import torch

from lsgsfw.io.errors import FormatError
from lsgsfw.io.ply import read_ply, write_ply
from lsgsfw.testing.scenes import random_scene
from lsgsfw.types import GaussianScene


def _assert_scenes_close(a: GaussianScene, b: GaussianScene) -> None:
    assert a.sh.shape == b.sh.shape
    torch.testing.assert_close(a.means, b.means)
    torch.testing.assert_close(a.quats, b.quats, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(a.scales, b.scales, atol=1e-7, rtol=1e-5)
    torch.testing.assert_close(a.opacities, b.opacities, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(a.sh, b.sh)


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
@pytest.mark.parametrize("sh_degree", [0, 1, 2, 3])
def test_round_trip(tmp_path, sh_degree, binary):
    scene = random_scene(num=50, sh_degree=sh_degree, seed=sh_degree)
    path = tmp_path / "map.ply"
    write_ply(path, scene, binary=binary)
    loaded = read_ply(path)
    assert loaded.sh_degree == sh_degree
    assert loaded.means.dtype == torch.float32
    assert len(loaded) == 50
    _assert_scenes_close(loaded, scene)
    header = path.read_bytes()[:200]
    assert (b"binary_little_endian" in header) == binary


def test_inria_layout_and_activations(tmp_path):
    """The on-disk values are the Inria ones: log scales, logit opacity, channel-major f_rest."""
    scene = random_scene(num=3, sh_degree=1, seed=1)
    path = tmp_path / "map.ply"
    write_ply(path, scene)
    vertex = plyfile.PlyData.read(str(path))["vertex"]
    names = [p.name for p in vertex.properties]
    assert names[:9] == ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    assert names[-8:] == ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    assert sum(n.startswith("f_rest_") for n in names) == 9
    data = vertex.data
    np.testing.assert_allclose(data["scale_1"], scene.scales[:, 1].log().numpy(), rtol=1e-5)
    p = scene.opacities.double().numpy()
    np.testing.assert_allclose(data["opacity"], np.log(p / (1 - p)), rtol=1e-4)
    # channel-major: f_rest_3 is coefficient 1 (first band-1 one) of the green channel
    np.testing.assert_allclose(data["f_rest_3"], scene.sh[:, 1, 1].numpy())
    np.testing.assert_allclose(data["f_rest_2"], scene.sh[:, 3, 0].numpy())


def _write_vertex(path, columns: dict[str, np.ndarray], text: bool = False) -> None:
    n = len(next(iter(columns.values())))
    arr = np.empty(n, dtype=[(k, "f4") for k in columns])
    for k, v in columns.items():
        arr[k] = v
    plyfile.PlyData([plyfile.PlyElement.describe(arr, "vertex")], text=text).write(str(path))


def _raw_columns(n: int = 4, num_rest: int = 0) -> dict[str, np.ndarray]:
    cols = {k: np.full(n, 0.1, np.float32) for k in ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2"]}
    cols.update({f"f_rest_{i}": np.zeros(n, np.float32) for i in range(num_rest)})
    cols.update({"opacity": np.zeros(n, np.float32), "scale_0": np.zeros(n, np.float32),
                 "scale_1": np.zeros(n, np.float32), "scale_2": np.zeros(n, np.float32)})
    cols.update({"rot_0": np.full(n, 2.0, np.float32), "rot_1": np.zeros(n, np.float32),
                 "rot_2": np.zeros(n, np.float32), "rot_3": np.zeros(n, np.float32)})
    return cols


def test_activations_on_read(tmp_path):
    path = tmp_path / "raw.ply"
    _write_vertex(path, _raw_columns())  # no normals: they are optional on read
    scene = read_ply(path)
    torch.testing.assert_close(scene.opacities, torch.full((4,), 0.5))
    torch.testing.assert_close(scene.scales, torch.ones(4, 3))
    torch.testing.assert_close(scene.quats, torch.tensor([[1.0, 0, 0, 0]]).repeat(4, 1))


def _expect_error(path, *fragments):
    with pytest.raises(FormatError) as info:
        read_ply(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message


def test_missing_properties(tmp_path):
    cols = _raw_columns()
    del cols["opacity"], cols["rot_2"]
    _write_vertex(tmp_path / "m.ply", cols)
    _expect_error(tmp_path / "m.ply", "missing", "opacity", "rot_2")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite(tmp_path, bad):
    cols = _raw_columns()
    cols["scale_1"][2] = bad
    _write_vertex(tmp_path / "nan.ply", cols)
    _expect_error(tmp_path / "nan.ply", "NaN/inf", "Gaussian 2", "scale_1")


@pytest.mark.parametrize("num_rest", [3, 10, 44])
def test_bad_f_rest_count(tmp_path, num_rest):
    _write_vertex(tmp_path / "rest.ply", _raw_columns(num_rest=num_rest))
    _expect_error(tmp_path / "rest.ply", f"{num_rest} f_rest_*", "0, 9, 24 or 45")


def test_zero_quaternion(tmp_path):
    cols = _raw_columns()
    cols["rot_0"][1] = 0.0
    _write_vertex(tmp_path / "q.ply", cols, text=True)
    _expect_error(tmp_path / "q.ply", "zero quaternion", "Gaussian 1")


def test_empty_file(tmp_path):
    (tmp_path / "empty.ply").write_bytes(b"")
    _expect_error(tmp_path / "empty.ply", "empty file")


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
def test_truncated_file(tmp_path, binary):
    path = tmp_path / "full.ply"
    write_ply(path, random_scene(num=20, sh_degree=1), binary=binary)
    data = path.read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[: len(data) - 150])
    _expect_error(tmp_path / "cut.ply", "truncated")


def test_not_a_ply(tmp_path):
    (tmp_path / "text.ply").write_text("hello, I am not a PLY\n")
    _expect_error(tmp_path / "text.ply", "not a valid PLY header")


def test_no_vertex_element(tmp_path):
    arr = np.zeros(3, dtype=[("a", "f4")])
    plyfile.PlyData([plyfile.PlyElement.describe(arr, "face_data")]).write(str(tmp_path / "nov.ply"))
    _expect_error(tmp_path / "nov.ply", "no 'vertex' element")


def test_zero_gaussians(tmp_path):
    _write_vertex(tmp_path / "zero.ply", {k: v[:0] for k, v in _raw_columns().items()})
    _expect_error(tmp_path / "zero.ply", "0 Gaussians")


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.ply"):
        read_ply(tmp_path / "nothere.ply")


def test_extreme_opacities_stay_finite(tmp_path):
    scene = random_scene(num=4)
    scene.opacities[:] = torch.tensor([0.0, 1.0, 0.5, 1e-9])
    write_ply(tmp_path / "ext.ply", scene)
    loaded = read_ply(tmp_path / "ext.ply")
    assert torch.isfinite(loaded.opacities).all()
    assert loaded.opacities[0] < 1e-6 and loaded.opacities[1] > 1 - 1e-6
