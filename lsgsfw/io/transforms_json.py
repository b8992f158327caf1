"""NeRF / instant-ngp / nerfstudio ``transforms.json`` import (and a writer).

Each frame has ``file_path`` and a ``transform_matrix``: camera-to-world with OpenGL camera axes
(x right, y up, z backwards). lsgsfw wants ``cam_from_world`` with OpenCV axes (y down, z
forward), so the camera's y and z axes are flipped before inverting.

Intrinsics come from ``fl_x``/``fl_y``/``cx``/``cy``/``w``/``h`` or, as in the Blender scenes, from
``camera_angle_x`` (and optionally ``camera_angle_y``); every key may be given at the top level
and overridden per frame. Missing ``w``/``h`` are read from the image header, missing ``cx``/``cy``
default to the image centre. Distortion ``k1 k2 p1 p2`` (OPENCV model) is undistorted at load
like a COLMAP camera; fisheye and other models are refused. Pixel centres are taken at +0.5
(``cx = w/2`` is the image centre), as everywhere in lsgsfw.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..types import Camera, View
from .colmap import ColmapCamera
from .errors import FormatError
from .image_loader import ImageLoader
from .images import image_size
from .undistort import Undistorter

OPENGL_FROM_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])  # flips the camera's y and z axes
INTRINSIC_KEYS = ("camera_angle_x", "camera_angle_y", "fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "k3", "k4", "p1", "p2", "camera_model")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".PNG", ".JPG", ".JPEG")


def _resolve_image(base: Path, file_path: str) -> Path:
    path = base / file_path
    if path.suffix or path.exists():
        return path
    for suffix in IMAGE_SUFFIXES:  # the Blender scenes omit the extension ("./train/r_0")
        if path.with_name(path.name + suffix).exists():
            return path.with_name(path.name + suffix)
    return path.with_name(path.name + ".png")


def _frame_camera(json_path: Path, index: int, params: dict[str, Any], image_path: Path) -> tuple[Camera, Undistorter | None]:
    def fail(problem: str) -> FormatError:
        return FormatError(json_path, f"frame {index} ({image_path.name}): {problem}")

    model = params.get("camera_model", "OPENCV")
    if model not in ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE"):
        raise fail(f"camera_model {model} is not supported (supported: OPENCV, PINHOLE)")
    if params.get("k3", 0.0) or params.get("k4", 0.0):
        raise fail("k3/k4 distortion is not supported (only k1 k2 p1 p2, OpenCV model)")
    if "w" in params and "h" in params:
        width, height = int(params["w"]), int(params["h"])
    else:
        try:
            width, height = image_size(image_path)
        except FileNotFoundError as e:
            raise fail(f"no 'w'/'h' given and the image to read them from is missing: {image_path}") from e
    if "fl_x" in params:
        fx = float(params["fl_x"])
    elif "camera_angle_x" in params:
        fx = 0.5 * width / math.tan(0.5 * float(params["camera_angle_x"]))
    else:
        raise fail("no focal length: give 'fl_x' or 'camera_angle_x'")
    if "fl_y" in params:
        fy = float(params["fl_y"])
    elif "camera_angle_y" in params:
        fy = 0.5 * height / math.tan(0.5 * float(params["camera_angle_y"]))
    else:
        fy = fx
    cx = float(params.get("cx", width / 2))
    cy = float(params.get("cy", height / 2))
    distortion = [float(params.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2")]
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy, *distortion)) or fx <= 0 or fy <= 0:
        raise fail(f"invalid intrinsics fx={fx} fy={fy} cx={cx} cy={cy} distortion={distortion}")
    if any(distortion):
        colmap_camera = ColmapCamera(index, "OPENCV", width, height, np.array([fx, fy, cx, cy, *distortion]), source=json_path)
        undistorter = Undistorter(colmap_camera)
        return undistorter.camera, undistorter
    return Camera.from_fxfycxcy(width, height, fx, fy, cx, cy), None


def _cam_from_world(json_path: Path, index: int, matrix: Any) -> torch.Tensor:
    try:
        c2w = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise FormatError(json_path, f"frame {index}: transform_matrix is not a numeric matrix ({e})") from e
    if c2w.shape == (3, 4):
        c2w = np.vstack([c2w, [0.0, 0.0, 0.0, 1.0]])
    if c2w.shape != (4, 4) or not np.isfinite(c2w).all():
        raise FormatError(json_path, f"frame {index}: transform_matrix must be a finite 4x4 (or 3x4) matrix, got shape {c2w.shape}")
    R = c2w[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-3 or np.linalg.det(R) < 0:
        raise FormatError(json_path, f"frame {index}: transform_matrix rotation is not a rotation (scaled, sheared or mirrored)")
    world_from_cam_cv = c2w @ OPENGL_FROM_OPENCV
    return torch.from_numpy(np.linalg.inv(world_from_cam_cv))


def read_transforms_json(path: str | Path, images_root: str | Path | None = None) -> list[View]:
    """Views (``cam_from_world``, pinhole camera, lazy image loader) of a ``transforms.json``.

    ``file_path`` is resolved against ``images_root`` (default: the folder of the json file).
    View names are the ``file_path`` strings as written.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: transforms.json not found")
    try:
        content = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FormatError(path, f"not valid JSON ({e})") from e
    if not isinstance(content, dict) or not isinstance(content.get("frames"), list):
        raise FormatError(path, "no 'frames' list at the top level")
    base = Path(images_root) if images_root is not None else path.parent
    shared = {k: content[k] for k in INTRINSIC_KEYS if k in content}
    views = []
    for index, frame in enumerate(content["frames"]):
        if not isinstance(frame, dict) or "file_path" not in frame or "transform_matrix" not in frame:
            raise FormatError(path, f"frame {index}: needs 'file_path' and 'transform_matrix'")
        image_path = _resolve_image(base, str(frame["file_path"]))
        params = {**shared, **{k: frame[k] for k in INTRINSIC_KEYS if k in frame}}
        camera, undistorter = _frame_camera(path, index, params, image_path)
        views.append(
            View(
                name=str(frame["file_path"]),
                camera=camera,
                cam_from_world=_cam_from_world(path, index, frame["transform_matrix"]),
                loader=ImageLoader(image_path, (camera.width, camera.height), undistorter),
                metadata={"frame_index": index, "image_path": str(image_path)},
            )
        )
    return views


def write_transforms_json(path: str | Path, views: list[View]) -> None:
    """Write views as a ``transforms.json`` (per-frame pinhole intrinsics, OpenGL camera-to-world).

    Intrinsics shared by all views go to the top level; the others are written per frame.
    """
    frames = []
    for view in views:
        if view.cam_from_world is None:
            raise ValueError(f"write_transforms_json: view {view.name!r} has no pose")
        world_from_cam_cv = np.linalg.inv(view.cam_from_world.detach().double().cpu().numpy())
        c2w_gl = world_from_cam_cv @ OPENGL_FROM_OPENCV  # the flip is its own inverse
        cam = view.camera
        frames.append({
            "file_path": view.name,
            "transform_matrix": c2w_gl.tolist(),
            "intrinsics": {"fl_x": cam.fx, "fl_y": cam.fy, "cx": cam.cx, "cy": cam.cy, "w": cam.width, "h": cam.height},
        })
    content: dict[str, Any] = {}
    for key in ("fl_x", "fl_y", "cx", "cy", "w", "h"):
        values = {frame["intrinsics"][key] for frame in frames}
        if len(values) == 1:
            content[key] = values.pop()
            for frame in frames:
                del frame["intrinsics"][key]
    for frame in frames:
        frame.update(frame.pop("intrinsics"))
    content["frames"] = frames
    Path(path).write_text(json.dumps(content, indent=2), encoding="utf-8")


__all__ = ["read_transforms_json", "write_transforms_json", "OPENGL_FROM_OPENCV"]
