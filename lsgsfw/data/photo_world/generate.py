"""Write one photo world into a folder in the standard (COLMAP) layout.

Layout written by :func:`generate_photo_world`::

    out_dir/
      images/frame_0000.jpg ...      queries (every `query_every`-th frame, "other day") as JPEG, database as PNG
      semantic/frame_0000.png ...    per-pixel class of every frame (materials.SEMANTIC_NAMES), for region analysis
      reference/frame_0000.png ...   each query's view on the database day without noise (what a perfect map shows)
      sparse/0/{cameras,images,points3D}.bin   PINHOLE camera, true poses, SfM-like sparse points
      photo_meta.json                parameters, versions, the two days, per-query photometry, scene summary

No map: the map of the photo world is fitted to the database photos (:mod:`.map_source`). The
layout and the flight are the Gaussian world's for the same parameters (same seed streams), so
the two worlds of a preset show the same city from the same poses.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ...geometry import pose_to_qvec_tvec
from ...io.images import write_image
from ..synthetic_uav.city import plan_city
from ..synthetic_uav.flight import camera_centres, flight_camera, plan_flight
from ..synthetic_uav.generate import frame_name, is_query_frame, scene_bounds
from ..synthetic_uav.presets import GENERATOR_VERSION, SyntheticUAVParams
from . import trace
from .materials import SEMANTIC_NAMES
from .params import PHOTO_WORLD_VERSION, PhotoWorldParams, photo_cache_hash
from .render import PhotoFrame, cast, render_photo
from .scene import PhotoScene, build_photo_scene
from .shading import Day, database_day, other_day, query_photo_day

META_FILE = "photo_meta.json"
# Seed streams: 0 flight and 1 city as the Gaussian world (2-4 are its map, photometry, points);
# the photo world's own streams come after them.
STREAM_FLIGHT, STREAM_CITY, STREAM_EXTRAS, STREAM_OTHER_DAY, STREAM_QUERY_PHOTO, STREAM_SENSOR = 0, 1, 5, 6, 7, 8
NUM_STREAMS = 9


def seed_streams(seed: int) -> list[np.random.SeedSequence]:
    return np.random.SeedSequence(seed).spawn(NUM_STREAMS)


def plan_photo_world(params: SyntheticUAVParams, photo: PhotoWorldParams):
    """(camera, poses ``[F, 4, 4]`` float64 torch, PhotoScene) of the world ``params`` describes."""
    params.validate()
    photo.validate()
    streams = seed_streams(params.seed)
    camera = flight_camera(params)
    poses = plan_flight(params, np.random.default_rng(streams[STREAM_FLIGHT]))
    bounds = scene_bounds(params, camera, poses)
    layout = plan_city(params, bounds, np.random.default_rng(streams[STREAM_CITY]))
    scene = build_photo_scene(layout, params, photo, np.random.default_rng(streams[STREAM_EXTRAS]))
    return camera, poses, scene


def flight_directions(centres: np.ndarray) -> np.ndarray:
    """``[F, 3]`` horizontal unit direction of travel at each frame (from its neighbours on the path)."""
    ahead = np.concatenate([centres[1:], centres[-1:]])
    behind = np.concatenate([centres[:1], centres[:-1]])
    step = ahead - behind
    step[:, 2] = 0.0
    norm = np.linalg.norm(step, axis=1, keepdims=True)
    return np.where(norm > 1e-9, step / np.maximum(norm, 1e-9), 0.0)


def frame_days(params: SyntheticUAVParams, photo: PhotoWorldParams, num_frames: int) -> list[Day]:
    """The day of every frame: database frames the presets' day, queries one "other day" each
    with its own exposure / gamma / white balance / haze / JPEG quality."""
    streams = seed_streams(params.seed)
    db_day = database_day(params)
    query_day = other_day(params, photo, np.random.default_rng(streams[STREAM_OTHER_DAY]))
    rng = np.random.default_rng(streams[STREAM_QUERY_PHOTO])
    return [query_photo_day(query_day, params, rng) if is_query_frame(i, params) else db_day for i in range(num_frames)]


def sparse_points(scene: PhotoScene, K: np.ndarray, cam_from_world: np.ndarray, image: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Surface points ``[m, 3]`` seen at pixel centres every ``stride`` pixels of one photo, with the
    photo's colour there ``[m, 3]`` uint8 (what SfM triangulates, without its noise)."""
    h, w, _ = image.shape
    first = stride // 2
    grid = trace.RayGrid(first + 0.5, first + 0.5, float(stride), float(stride), len(range(first, w, stride)), len(range(first, h, stride)))
    o, d, hits = cast(scene, K, cam_from_world, grid)
    seen = np.isfinite(hits.t)
    points = hits.points(o, d)[seen]
    rows, cols = np.divmod(np.flatnonzero(seen), grid.nu)
    colours = np.round(image[first + rows * stride, first + cols * stride] * 255).clip(0, 255).astype(np.uint8)
    return points, colours


def one_per_voxel(points: np.ndarray, colours: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The first point of each ``voxel``-sized cell (frame order: the earliest photo wins)."""
    if len(points) == 0:
        return points, colours
    _, first = np.unique(np.floor(points / voxel).astype(np.int64), axis=0, return_index=True)
    first = np.sort(first)
    return points[first], colours[first]


def _write_colmap(out_dir: Path, camera, names: list[str], poses: np.ndarray, points: np.ndarray, colours: np.ndarray) -> None:
    from ...io.colmap import ColmapCamera, ColmapImage, ColmapPoint3D, write_model

    cameras = {1: ColmapCamera(1, "PINHOLE", camera.width, camera.height, np.array([camera.fx, camera.fy, camera.cx, camera.cy]))}
    images = {}
    for image_id, (name, pose) in enumerate(zip(names, poses), start=1):
        qvec, tvec = pose_to_qvec_tvec(torch.from_numpy(pose))
        images[image_id] = ColmapImage(image_id, np.array(qvec), np.array(tvec), 1, name)
    empty = np.zeros(0, dtype=np.int32)  # no tracks: the poses are known, nothing was matched
    points3d = {k + 1: ColmapPoint3D(k + 1, points[k], colours[k], 0.0, empty, empty) for k in range(len(points))}
    write_model(out_dir / "sparse" / "0", cameras, images, points3d, ext=".bin")


def render_frame(scene: PhotoScene, camera, pose: np.ndarray, day: Day, photo: PhotoWorldParams, seed: np.random.SeedSequence, direction: np.ndarray) -> PhotoFrame:
    """The photo of one frame (sensor noise from its own seed: frames can be rendered in any order)."""
    return render_photo(scene, camera.K.numpy(), pose, camera.width, camera.height, day, photo, np.random.default_rng(seed), direction)


def generate_photo_world(params: SyntheticUAVParams, photo: PhotoWorldParams, out_dir: str | Path, preset: str | None = None) -> Path:
    """Render the photo world of ``params`` / ``photo`` into ``out_dir`` (created); returns ``out_dir``.

    Deterministic for ``params.seed``. Takes a few seconds per 320x240 frame on one core.
    """
    out_dir = Path(out_dir)
    for sub in ("images", "semantic", "reference"):
        (out_dir / sub).mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    camera, poses_t, scene = plan_photo_world(params, photo)
    poses = poses_t.numpy()
    timings = {"scene": time.perf_counter() - start}
    names = [frame_name(i, is_query_frame(i, params)) for i in range(len(poses))]
    days = frame_days(params, photo, len(poses))
    directions = flight_directions(camera_centres(poses_t))
    frame_seeds = seed_streams(params.seed)[STREAM_SENSOR].spawn(len(poses))
    K = camera.K.numpy()
    noiseless = replace(photo, read_noise=0.0, shot_noise=0.0)

    t = time.perf_counter()
    all_points, all_colours, queries = [], [], {}
    for i, (name, pose, day) in enumerate(zip(names, poses, days)):
        frame = render_frame(scene, camera, pose, day, photo, frame_seeds[i], directions[i])
        semantic_name = Path(name).with_suffix(".png").name
        write_image(out_dir / "semantic" / semantic_name, frame.semantic)  # uint8 class ids, grey PNG
        if is_query_frame(i, params):
            write_image(out_dir / "images" / name, frame.image, jpeg_quality=int(day.extra["jpeg_quality"]))
            # the query's view on the database day, noise-free: what a perfect map would render there
            reference = render_frame(scene, camera, pose, days[_first_database(params)], noiseless, frame_seeds[i], directions[i])
            write_image(out_dir / "reference" / semantic_name, reference.image)
            queries[name] = {
                "photometric": day.to_dict(), "semantic": f"semantic/{semantic_name}", "reference": f"reference/{semantic_name}",
                "semantic_share": _class_shares(frame.semantic),
            }
            continue
        write_image(out_dir / "images" / name, frame.image)
        points, colours = sparse_points(scene, K, pose, frame.image, photo.points_stride_px)
        all_points.append(points)
        all_colours.append(colours)
    timings["render"] = time.perf_counter() - t
    timings["per_frame"] = timings["render"] / len(poses)

    points, colours = one_per_voxel(np.concatenate(all_points), np.concatenate(all_colours), photo.points_voxel)
    _write_colmap(out_dir, camera, names, poses, points, colours)
    timings["total"] = time.perf_counter() - start
    meta = _metadata(params, photo, preset, camera, names, days, queries, scene, len(points), timings)
    (out_dir / META_FILE).write_text(json.dumps(meta, indent=1))
    return out_dir


def _first_database(params: SyntheticUAVParams) -> int:
    return next(i for i in range(params.query_every) if not is_query_frame(i, params))


def _class_shares(semantic: np.ndarray) -> dict[str, float]:
    counts = np.bincount(semantic.ravel(), minlength=len(SEMANTIC_NAMES)) / semantic.size
    return {name: round(float(c), 5) for name, c in zip(SEMANTIC_NAMES, counts) if c > 0}


def _metadata(params, photo, preset, camera, names, days, queries, scene: PhotoScene, num_points: int, timings: dict[str, float]) -> dict[str, Any]:
    query_days = [d for i, d in enumerate(days) if is_query_frame(i, params)]
    return {
        "generator": "lsgsfw.data.photo_world",
        "generator_version": GENERATOR_VERSION,
        "photo_world_version": PHOTO_WORLD_VERSION,
        "preset": preset,
        "params_hash": photo_cache_hash(params, photo),
        "params": params.to_dict(),
        "photo": photo.to_dict(),
        "units": "metres",
        "camera": {"model": "PINHOLE", "width": camera.width, "height": camera.height, "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy},
        "frames": [{"name": n, "role": "query" if is_query_frame(i, params) else "database"} for i, n in enumerate(names)],
        "database_day": days[[i for i in range(len(days)) if not is_query_frame(i, params)][0]].to_dict(),
        "query_day_sun": {"azimuth_deg": query_days[0].sun_azimuth_deg, "elevation_deg": query_days[0].sun_elevation_deg} if query_days else None,
        "queries": queries,
        "semantic_classes": list(SEMANTIC_NAMES),
        "num_points3D": num_points,
        "scene": scene.summary(),
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }
