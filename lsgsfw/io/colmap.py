"""COLMAP sparse models (cameras, images, points3D), text and binary, read and write.

The formats are COLMAP's own (``colmap model_converter`` output). Supported camera models:
SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV; any other model is refused with a
:class:`FormatError` naming the model and the file. Poses are COLMAP's ``cam_from_world``
(qvec wxyz, tvec), which is also lsgsfw's convention. COLMAP puts pixel centres at +0.5, as
lsgsfw does, so the intrinsics are used as they are.

Binary files are parsed with ``struct``/``numpy``: 2D points and tracks are read as whole
arrays (no Python loop per 2D point); points3D still loop once per 3D point because each
track has its own length.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..geometry import pose_from_qvec_tvec
from ..types import Camera
from .errors import FormatError

# COLMAP model id -> (name, number of params); the full COLMAP table so that an unsupported
# model in a binary file is named in the error.
CAMERA_MODELS: dict[int, tuple[str, int]] = {
    0: ("SIMPLE_PINHOLE", 3),
    1: ("PINHOLE", 4),
    2: ("SIMPLE_RADIAL", 4),
    3: ("RADIAL", 5),
    4: ("OPENCV", 8),
    5: ("OPENCV_FISHEYE", 8),
    6: ("FULL_OPENCV", 12),
    7: ("FOV", 5),
    8: ("SIMPLE_RADIAL_FISHEYE", 4),
    9: ("RADIAL_FISHEYE", 5),
    10: ("THIN_PRISM_FISHEYE", 12),
    11: ("RAD_TAN_THIN_PRISM_FISHEYE", 16),
}
SUPPORTED_MODELS = ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV")
MODEL_IDS = {name: model_id for model_id, (name, _) in CAMERA_MODELS.items()}
NUM_PARAMS = {name: count for name, count in CAMERA_MODELS.values()}
PINHOLE_MODELS = ("SIMPLE_PINHOLE", "PINHOLE")
MODEL_FILES = ("cameras", "images", "points3D")


@dataclass
class ColmapCamera:
    """One COLMAP camera. ``params`` in COLMAP's order for ``model`` (e.g. OPENCV: fx fy cx cy k1 k2 p1 p2).

    ``source`` is the file it was read from (for error messages); not compared.
    """

    camera_id: int
    model: str
    width: int
    height: int
    params: np.ndarray  # [P] float64
    source: Path | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        self.params = np.asarray(self.params, dtype=np.float64)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ColmapCamera):
            return NotImplemented
        return (self.camera_id, self.model, self.width, self.height) == (
            other.camera_id, other.model, other.width, other.height
        ) and np.array_equal(self.params, other.params)

    @property
    def is_distorted(self) -> bool:
        """True when the model has distortion parameters and any of them is non-zero."""
        return self.model not in PINHOLE_MODELS and bool(np.any(distortion_coefficients(self) != 0))


@dataclass
class ColmapImage:
    """One registered COLMAP image: pose ``cam_from_world`` as qvec (wxyz) and tvec, and its 2D points."""

    image_id: int
    qvec: np.ndarray  # [4] wxyz
    tvec: np.ndarray  # [3]
    camera_id: int
    name: str
    xys: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # [N, 2] float64
    point3D_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [N], -1: none

    def __post_init__(self) -> None:
        self.qvec = np.asarray(self.qvec, dtype=np.float64)
        self.tvec = np.asarray(self.tvec, dtype=np.float64)
        self.xys = np.asarray(self.xys, dtype=np.float64).reshape(-1, 2)
        self.point3D_ids = np.asarray(self.point3D_ids, dtype=np.int64).reshape(-1)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ColmapImage):
            return NotImplemented
        return (
            (self.image_id, self.camera_id, self.name) == (other.image_id, other.camera_id, other.name)
            and np.array_equal(self.qvec, other.qvec)
            and np.array_equal(self.tvec, other.tvec)
            and np.array_equal(self.xys, other.xys)
            and np.array_equal(self.point3D_ids, other.point3D_ids)
        )

    def cam_from_world(self) -> torch.Tensor:
        """``[4, 4]`` float64 world-to-camera pose."""
        return pose_from_qvec_tvec(self.qvec, self.tvec, dtype=torch.float64)


@dataclass
class ColmapPoint3D:
    """One triangulated point with its track (image ids and 2D point indices)."""

    point3D_id: int
    xyz: np.ndarray  # [3] float64
    rgb: np.ndarray  # [3] uint8
    error: float
    image_ids: np.ndarray  # [L] int32
    point2D_idxs: np.ndarray  # [L] int32

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ColmapPoint3D):
            return NotImplemented
        return (
            self.point3D_id == other.point3D_id
            and float(self.error) == float(other.error)
            and np.array_equal(self.xyz, other.xyz)
            and np.array_equal(self.rgb, other.rgb)
            and np.array_equal(self.image_ids, other.image_ids)
            and np.array_equal(self.point2D_idxs, other.point2D_idxs)
        )


# ---------------------------------------------------------------------------------------------
# Cameras: intrinsics and distortion
# ---------------------------------------------------------------------------------------------


def _camera_source(cam: ColmapCamera) -> str:
    return str(cam.source) if cam.source is not None else f"<camera {cam.camera_id}>"


def check_camera_model(cam: ColmapCamera, path: str | Path | None = None) -> None:
    """Raise :class:`FormatError` unless ``cam`` is one of :data:`SUPPORTED_MODELS` with the right param count,
    a positive size, finite params and positive focal lengths."""
    where = path if path is not None else _camera_source(cam)
    if cam.model not in SUPPORTED_MODELS:
        raise FormatError(
            where,
            f"camera {cam.camera_id} uses camera model {cam.model}, which is not supported "
            f"(supported: {', '.join(SUPPORTED_MODELS)})",
        )
    if len(cam.params) != NUM_PARAMS[cam.model]:
        raise FormatError(
            where, f"camera {cam.camera_id} ({cam.model}) has {len(cam.params)} params, expected {NUM_PARAMS[cam.model]}"
        )
    focal = cam.params[:1] if cam.model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL") else cam.params[:2]
    if cam.width < 1 or cam.height < 1 or not np.isfinite(cam.params).all() or not (focal > 0).all():
        raise FormatError(
            where, f"camera {cam.camera_id} ({cam.model}, {cam.width}x{cam.height}) needs a positive size, finite params "
                   f"and focal lengths > 0, got {np.asarray(cam.params).tolist()}"
        )


def intrinsics_matrix(cam: ColmapCamera) -> np.ndarray:
    """``[3, 3]`` K of a supported model (the distortion, if any, is not in K)."""
    check_camera_model(cam)
    p = cam.params
    if cam.model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"):
        fx = fy = p[0]
        cx, cy = p[1], p[2]
    else:  # PINHOLE, OPENCV
        fx, fy, cx, cy = p[:4]
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def distortion_coefficients(cam: ColmapCamera) -> np.ndarray:
    """OpenCV ``(k1, k2, p1, p2)`` of a supported model (zeros for pinhole models)."""
    check_camera_model(cam)
    p = cam.params
    if cam.model == "SIMPLE_RADIAL":
        return np.array([p[3], 0.0, 0.0, 0.0])
    if cam.model == "RADIAL":
        return np.array([p[3], p[4], 0.0, 0.0])
    if cam.model == "OPENCV":
        return np.array(p[4:8], dtype=np.float64)
    return np.zeros(4)


def pinhole_camera(cam: ColmapCamera) -> Camera:
    """The :class:`Camera` of a model without distortion.

    SIMPLE_PINHOLE and PINHOLE, and the distorted models when all their distortion parameters are 0.
    Raises :class:`FormatError` for a camera with distortion (use :mod:`lsgsfw.io.undistort`).
    """
    check_camera_model(cam)
    if cam.is_distorted:
        raise FormatError(
            _camera_source(cam),
            f"camera {cam.camera_id} ({cam.model}) has distortion {distortion_coefficients(cam).tolist()}; "
            "undistort it with lsgsfw.io.undistort.Undistorter instead of using it as a pinhole",
        )
    return Camera(int(cam.width), int(cam.height), torch.from_numpy(intrinsics_matrix(cam)))


# ---------------------------------------------------------------------------------------------
# Model folders
# ---------------------------------------------------------------------------------------------


def detect_model_format(path: str | Path) -> str:
    """``".bin"`` or ``".txt"``: the format of the model in folder ``path`` (binary preferred)."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: COLMAP model folder not found")
    for ext in (".bin", ".txt"):
        if all((path / f"{name}{ext}").is_file() for name in ("cameras", "images")):
            return ext
    present = sorted(p.name for p in path.iterdir())
    raise FormatError(
        path, f"no COLMAP model (cameras.bin + images.bin or cameras.txt + images.txt) in the folder; it holds {present}"
    )


def find_model_dir(root: str | Path) -> Path:
    """The COLMAP model folder of a dataset: ``root/sparse/0``, ``root/sparse`` or ``root`` itself."""
    root = Path(root)
    candidates = [root / "sparse" / "0", root / "sparse", root]
    for candidate in candidates:
        if candidate.is_dir() and any(
            (candidate / f"cameras{ext}").is_file() and (candidate / f"images{ext}").is_file() for ext in (".bin", ".txt")
        ):
            return candidate
    raise FileNotFoundError(
        f"{root}: no COLMAP model (cameras + images, .bin or .txt) in any of "
        f"{', '.join(str(c) for c in candidates)}"
    )


def read_model(
    path: str | Path, with_points3D: bool = True
) -> tuple[dict[int, ColmapCamera], dict[int, ColmapImage], dict[int, ColmapPoint3D]]:
    """Read a COLMAP model folder (``.bin`` or ``.txt``, detected; binary if both are there).

    A missing points3D file gives ``{}``; ``with_points3D=False`` skips reading it (faster when
    only cameras and poses are needed).
    """
    path = Path(path)
    ext = detect_model_format(path)
    points_file = path / f"points3D{ext}"
    read_points = with_points3D and points_file.is_file()
    if ext == ".bin":
        cameras = read_cameras_binary(path / "cameras.bin")
        images = read_images_binary(path / "images.bin")
        points3D = read_points3D_binary(points_file) if read_points else {}
    else:
        cameras = read_cameras_text(path / "cameras.txt")
        images = read_images_text(path / "images.txt")
        points3D = read_points3D_text(points_file) if read_points else {}
    for image in images.values():
        if image.camera_id not in cameras:
            raise FormatError(path / f"images{ext}", f"image {image.name!r} refers to camera {image.camera_id}, which is not in cameras{ext}")
        # a NaN or zero quaternion would become a NaN pose that every later stage carries silently
        if not (np.isfinite(image.qvec).all() and np.isfinite(image.tvec).all() and np.linalg.norm(image.qvec) > 1e-12):
            raise FormatError(path / f"images{ext}", f"image {image.name!r} has a pose that is not finite or a zero quaternion "
                                                     f"(qvec {image.qvec.tolist()}, tvec {image.tvec.tolist()})")
    return cameras, images, points3D


def write_model(
    path: str | Path,
    cameras: dict[int, ColmapCamera],
    images: dict[int, ColmapImage],
    points3D: dict[int, ColmapPoint3D],
    ext: str = ".bin",
) -> None:
    """Write a COLMAP model into folder ``path`` (created) as ``.bin`` or ``.txt``."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    if ext == ".bin":
        write_cameras_binary(path / "cameras.bin", cameras)
        write_images_binary(path / "images.bin", images)
        write_points3D_binary(path / "points3D.bin", points3D)
    elif ext == ".txt":
        write_cameras_text(path / "cameras.txt", cameras)
        write_images_text(path / "images.txt", images)
        write_points3D_text(path / "points3D.txt", points3D)
    else:
        raise ValueError(f"write_model: ext must be '.bin' or '.txt', got {ext!r}")


# ---------------------------------------------------------------------------------------------
# Text format
# ---------------------------------------------------------------------------------------------


def _data_lines(path: Path):
    """(line number, stripped line) of the non-comment, non-empty lines of a text file."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            line = line.strip()
            if line and not line.startswith("#"):
                yield number, line


def _parse_camera(path: Path, number: int, fields: list[str]) -> ColmapCamera:
    if len(fields) < 4:
        raise FormatError(path, f"line {number}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS...', got {' '.join(fields)!r}")
    try:
        cam = ColmapCamera(int(fields[0]), fields[1], int(fields[2]), int(fields[3]), np.array([float(v) for v in fields[4:]]), source=path)
    except ValueError as e:
        raise FormatError(path, f"line {number}: {e}") from e
    check_camera_model(cam, f"{path} line {number}")
    return cam


def read_cameras_text(path: str | Path) -> dict[int, ColmapCamera]:
    path = Path(path)
    cameras = {}
    for number, line in _data_lines(path):
        cam = _parse_camera(path, number, line.split())
        cameras[cam.camera_id] = cam
    return cameras


def read_images_text(path: str | Path) -> dict[int, ColmapImage]:
    """``images.txt``: two lines per image (pose line, then the 2D points line, which may be empty)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    images = {}
    with open(path, encoding="utf-8") as f:
        lines = [(n, line.rstrip("\n")) for n, line in enumerate(f, start=1) if not line.startswith("#")]
    # drop trailing blank lines only: an empty points line is meaningful (image without 2D points)
    while lines and not lines[-1][1].strip():
        lines.pop()
    i = 0
    while i < len(lines):
        number, header = lines[i]
        if not header.strip():
            i += 1
            continue
        fields = header.split()
        if len(fields) < 10:
            raise FormatError(path, f"line {number}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME', got {header!r}")
        points_line = lines[i + 1][1] if i + 1 < len(lines) else ""
        try:
            values = np.array(points_line.split(), dtype=np.float64).reshape(-1, 3)
            image = ColmapImage(
                image_id=int(fields[0]),
                qvec=np.array(fields[1:5], dtype=np.float64),
                tvec=np.array(fields[5:8], dtype=np.float64),
                camera_id=int(fields[8]),
                name=" ".join(fields[9:]),
                xys=values[:, :2],
                point3D_ids=values[:, 2].astype(np.int64),
            )
        except ValueError as e:
            raise FormatError(path, f"lines {number}-{number + 1}: {e}") from e
        images[image.image_id] = image
        i += 2
    return images


def read_points3D_text(path: str | Path) -> dict[int, ColmapPoint3D]:
    path = Path(path)
    points = {}
    for number, line in _data_lines(path):
        fields = line.split()
        if len(fields) < 8 or (len(fields) - 8) % 2:
            raise FormatError(path, f"line {number}: expected 'POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...'")
        try:
            track = np.array(fields[8:], dtype=np.int64).reshape(-1, 2)
            point = ColmapPoint3D(
                point3D_id=int(fields[0]),
                xyz=np.array(fields[1:4], dtype=np.float64),
                rgb=np.array(fields[4:7], dtype=np.int64).astype(np.uint8),
                error=float(fields[7]),
                image_ids=track[:, 0].astype(np.int32),
                point2D_idxs=track[:, 1].astype(np.int32),
            )
        except ValueError as e:
            raise FormatError(path, f"line {number}: {e}") from e
        points[point.point3D_id] = point
    return points


def write_cameras_text(path: str | Path, cameras: dict[int, ColmapCamera]) -> None:
    lines = [
        "# Camera list with one line of data per camera:",
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
        f"# Number of cameras: {len(cameras)}",
    ]
    for cam in cameras.values():
        lines.append(" ".join([str(cam.camera_id), cam.model, str(cam.width), str(cam.height), *(repr(float(v)) for v in cam.params)]))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_images_text(path: str | Path, images: dict[int, ColmapImage]) -> None:
    mean_obs = np.mean([len(im.point3D_ids) for im in images.values()]) if images else 0.0
    lines = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
        f"# Number of images: {len(images)}, mean observations per image: {mean_obs}",
    ]
    for im in images.values():
        pose = " ".join(repr(float(v)) for v in (*im.qvec, *im.tvec))
        lines.append(f"{im.image_id} {pose} {im.camera_id} {im.name}")
        lines.append(" ".join(f"{float(x)!r} {float(y)!r} {int(pid)}" for (x, y), pid in zip(im.xys, im.point3D_ids)))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_points3D_text(path: str | Path, points3D: dict[int, ColmapPoint3D]) -> None:
    mean_track = np.mean([len(p.image_ids) for p in points3D.values()]) if points3D else 0.0
    lines = [
        "# 3D point list with one line of data per point:",
        "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
        f"# Number of points: {len(points3D)}, mean track length: {mean_track}",
    ]
    for p in points3D.values():
        track = " ".join(f"{int(i)} {int(j)}" for i, j in zip(p.image_ids, p.point2D_idxs))
        xyz = " ".join(repr(float(v)) for v in p.xyz)
        rgb = " ".join(str(int(v)) for v in p.rgb)
        lines.append(f"{p.point3D_id} {xyz} {rgb} {float(p.error)!r} {track}".rstrip())
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


# ---------------------------------------------------------------------------------------------
# Binary format (little endian)
# ---------------------------------------------------------------------------------------------


class _Reader:
    """Bounds-checked little-endian reads from a file's bytes; errors name the file."""

    def __init__(self, path: Path) -> None:
        if not path.is_file():
            raise FileNotFoundError(f"{path}: file not found")
        self.path = path
        self.buffer = path.read_bytes()
        self.offset = 0

    def unpack(self, fmt: str) -> tuple:
        size = struct.calcsize(fmt)
        if self.offset + size > len(self.buffer):
            raise FormatError(self.path, f"truncated file: needs {size} more bytes at offset {self.offset}, file has {len(self.buffer)}")
        values = struct.unpack_from(fmt, self.buffer, self.offset)
        self.offset += size
        return values

    def array(self, dtype: np.dtype, count: int) -> np.ndarray:
        dtype = np.dtype(dtype)
        size = dtype.itemsize * count
        if count < 0 or self.offset + size > len(self.buffer):
            raise FormatError(self.path, f"truncated file: needs {size} bytes at offset {self.offset}, file has {len(self.buffer)}")
        values = np.frombuffer(self.buffer, dtype=dtype, count=count, offset=self.offset).copy()
        self.offset += size
        return values

    def string(self) -> str:
        end = self.buffer.find(b"\x00", self.offset)
        if end < 0:
            raise FormatError(self.path, f"truncated file: unterminated image name at offset {self.offset}")
        value = self.buffer[self.offset : end].decode("utf-8")
        self.offset = end + 1
        return value

    def finish(self) -> None:
        if self.offset != len(self.buffer):
            raise FormatError(self.path, f"{len(self.buffer) - self.offset} unexpected trailing bytes after the model data")


def read_cameras_binary(path: str | Path) -> dict[int, ColmapCamera]:
    path = Path(path)
    reader = _Reader(path)
    cameras = {}
    (count,) = reader.unpack("<Q")
    for _ in range(count):
        camera_id, model_id, width, height = reader.unpack("<iiQQ")
        if model_id not in CAMERA_MODELS:
            raise FormatError(path, f"camera {camera_id} has unknown camera model id {model_id}")
        model, num_params = CAMERA_MODELS[model_id]
        cam = ColmapCamera(camera_id, model, int(width), int(height), reader.array("<f8", num_params), source=path)
        check_camera_model(cam, path)
        cameras[camera_id] = cam
    reader.finish()
    return cameras


_POINT2D_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("point3D_id", "<i8")])


def read_images_binary(path: str | Path) -> dict[int, ColmapImage]:
    path = Path(path)
    reader = _Reader(path)
    images = {}
    (count,) = reader.unpack("<Q")
    for _ in range(count):
        image_id, qw, qx, qy, qz, tx, ty, tz, camera_id = reader.unpack("<I7dI")
        name = reader.string()
        (num_points,) = reader.unpack("<Q")
        points = reader.array(_POINT2D_DTYPE, num_points)
        images[image_id] = ColmapImage(
            image_id=image_id,
            qvec=np.array([qw, qx, qy, qz]),
            tvec=np.array([tx, ty, tz]),
            camera_id=camera_id,
            name=name,
            xys=np.stack([points["x"], points["y"]], axis=-1),
            point3D_ids=points["point3D_id"],
        )
    reader.finish()
    return images


_POINT3D_HEADER = np.dtype([("id", "<u8"), ("xyz", "<f8", (3,)), ("rgb", "u1", (3,)), ("error", "<f8"), ("track_length", "<u8")])


def read_points3D_binary(path: str | Path) -> dict[int, ColmapPoint3D]:
    """``points3D.bin``. Records have variable length (the track), so one cheap pass finds the record
    offsets; headers and tracks are then gathered with numpy in bulk."""
    path = Path(path)
    reader = _Reader(path)
    (count,) = reader.unpack("<Q")
    buffer = reader.buffer
    header_size = _POINT3D_HEADER.itemsize  # 43 bytes, packed
    offsets = np.empty(count, dtype=np.int64)
    lengths = np.empty(count, dtype=np.int64)
    length_at = struct.Struct("<Q")
    offset = reader.offset
    end = len(buffer)
    for i in range(count):
        if offset + header_size > end:
            raise FormatError(path, f"truncated file: point {i} of {count} starts at offset {offset}, file has {end} bytes")
        offsets[i] = offset
        length = length_at.unpack_from(buffer, offset + header_size - 8)[0]
        lengths[i] = length
        offset += header_size + 8 * length
    if offset > end:
        raise FormatError(path, f"truncated file: the last track ends at offset {offset}, file has {end} bytes")
    reader.offset = offset
    reader.finish()

    data = np.frombuffer(buffer, dtype=np.uint8)
    headers = data[offsets[:, None] + np.arange(header_size)].copy().view(_POINT3D_HEADER).reshape(-1)  # [N]
    # all track entries: (image_id, point2D_idx) int32 pairs, 8 bytes each, after each header
    total = int(lengths.sum())
    starts = np.repeat(offsets + header_size, lengths) + 8 * (np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths))
    tracks = data[starts[:, None] + np.arange(8)].copy().view("<i4").reshape(-1, 2) if total else np.zeros((0, 2), np.int32)
    image_ids, point2D_idxs = tracks[:, 0].copy(), tracks[:, 1].copy()
    ends = np.cumsum(lengths).tolist()
    begins = [0, *ends[:-1]]
    ids, errors = headers["id"].tolist(), headers["error"].tolist()
    xyz, rgb = list(headers["xyz"].astype(np.float64)), list(headers["rgb"].copy())  # row views
    return {
        ids[i]: ColmapPoint3D(ids[i], xyz[i], rgb[i], errors[i], image_ids[begins[i] : ends[i]], point2D_idxs[begins[i] : ends[i]])
        for i in range(count)
    }


def write_cameras_binary(path: str | Path, cameras: dict[int, ColmapCamera]) -> None:
    chunks = [struct.pack("<Q", len(cameras))]
    for cam in cameras.values():
        if cam.model not in MODEL_IDS:
            raise ValueError(f"camera {cam.camera_id}: unknown camera model {cam.model!r}")
        chunks.append(struct.pack("<iiQQ", cam.camera_id, MODEL_IDS[cam.model], cam.width, cam.height))
        chunks.append(np.asarray(cam.params, dtype="<f8").tobytes())
    Path(path).write_bytes(b"".join(chunks))


def write_images_binary(path: str | Path, images: dict[int, ColmapImage]) -> None:
    chunks = [struct.pack("<Q", len(images))]
    for im in images.values():
        chunks.append(struct.pack("<I7dI", im.image_id, *map(float, im.qvec), *map(float, im.tvec), im.camera_id))
        chunks.append(im.name.encode("utf-8") + b"\x00")
        points = np.empty(len(im.point3D_ids), dtype=_POINT2D_DTYPE)
        points["x"], points["y"], points["point3D_id"] = im.xys[:, 0], im.xys[:, 1], im.point3D_ids
        chunks.append(struct.pack("<Q", len(points)))
        chunks.append(points.tobytes())
    Path(path).write_bytes(b"".join(chunks))


def write_points3D_binary(path: str | Path, points3D: dict[int, ColmapPoint3D]) -> None:
    header = struct.Struct("<Q3d3BdQ")
    chunks = [struct.pack("<Q", len(points3D))]
    for p in points3D.values():
        chunks.append(header.pack(p.point3D_id, *map(float, p.xyz), *map(int, p.rgb), float(p.error), len(p.image_ids)))
        chunks.append(np.stack([p.image_ids, p.point2D_idxs], axis=-1).astype("<i4").tobytes())
    Path(path).write_bytes(b"".join(chunks))


__all__ = [
    "ColmapCamera", "ColmapImage", "ColmapPoint3D", "CAMERA_MODELS", "SUPPORTED_MODELS",
    "read_model", "write_model", "detect_model_format", "find_model_dir", "pinhole_camera",
    "intrinsics_matrix", "distortion_coefficients", "check_camera_model",
    "read_cameras_text", "read_images_text", "read_points3D_text",
    "write_cameras_text", "write_images_text", "write_points3D_text",
    "read_cameras_binary", "read_images_binary", "read_points3D_binary",
    "write_cameras_binary", "write_images_binary", "write_points3D_binary",
]
