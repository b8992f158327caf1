"""Generate one synthetic UAV dataset into a folder in the standard (COLMAP) layout.

Layout written by :func:`generate_synthetic_uav`::

    out_dir/
      images/frame_0000.jpg ...     queries (every `query_every`-th frame) as JPEG, database as PNG
      sparse/0/{cameras,images,points3D}.bin   PINHOLE camera, every frame with its true pose
      map.ply                       the degraded map the localizer gets (Inria layout)
      gt_map.ply                    the ground-truth scene the images were rendered from
      synthetic_meta.json           parameters, generator version, query flags, statistics

The database images are clean renders of the ground truth; queries get photometric changes,
sensor noise and JPEG compression. Scene units are metres.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ...geometry import pose_to_qvec_tvec
from ...interfaces import Renderer
from ...io.jsonable import jsonable
from ...types import Camera, GaussianScene
from .city import LABEL_FLOATER, LABEL_NAMES, SH_C0, City, build_city
from .degrade import DegradedMap, degrade_map, flag_challenging, photometric_variation, place_bad_regions
from .flight import flight_camera, ground_footprint, plan_flight
from .presets import GENERATOR_VERSION, SyntheticUAVParams

META_FILE = "synthetic_meta.json"
RENDER_BATCH = 4  # poses per render call (amortises the renderer's per-call work)
BADNESS_VISIBLE = 0.2  # a pixel counts as "badly reconstructed" above this rendered badness
DEFAULT_RENDERER = "torch"  # the renderer the cached datasets were made with


def frame_name(index: int, is_query: bool) -> str:
    """File name of frame ``index``; sorting the names keeps the flight order."""
    return f"frame_{index:04d}.{'jpg' if is_query else 'png'}"


def is_query_frame(index: int, params: SyntheticUAVParams) -> bool:
    """The paper's split, as the loader applies it: every ``query_every``-th frame is a query."""
    return index % params.query_every == params.query_offset


def scene_bounds(params: SyntheticUAVParams, camera: Camera, cam_from_world: torch.Tensor) -> tuple[float, float, float, float]:
    """Ground rectangle covering every frame's footprint plus ``params.margin``."""
    points = ground_footprint(camera, cam_from_world, 4.0 * params.altitude)
    lo = points.min(0) - params.margin
    hi = points.max(0) + params.margin
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _default_renderer() -> Renderer:
    """The ``torch`` renderer with default options, built through the registry: the core imports
    no plugin, so ``$LSGSFW_DISABLE_PLUGINS`` and third-party renderers apply here too."""
    from ...plugin import get_registry

    registry = get_registry()
    return registry.create("renderer", registry.default_config("renderer", DEFAULT_RENDERER))


@contextlib.contextmanager
def _single_threaded():
    """Render with one torch thread: the images do not depend on the machine's thread count (the
    reduction order does), and an oversubscribed machine (parallel test runs) is not slowed down
    by spinning thread pools, which measured 10-25x slower than one thread under load."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@torch.no_grad()
def _render_rgb(renderer: Renderer, scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor, batch: int = RENDER_BATCH) -> np.ndarray:
    """``[F, H, W, 3]`` float32 renders (black background) of poses ``[F, 4, 4]``, ``batch`` at a time."""
    chunks = []
    for start in range(0, len(cam_from_world), batch):
        out = renderer.render(scene, camera, cam_from_world[start : start + batch].to(torch.float32))
        chunks.append(out.rgb.clamp(0.0, 1.0).numpy().astype(np.float32).reshape(-1, camera.height, camera.width, 3))
    return np.concatenate(chunks)


def _badness_scene(scene: GaussianScene, badness: np.ndarray) -> GaussianScene:
    """The ground truth coloured grey by how badly each Gaussian is reconstructed (for coverage renders)."""
    grey = torch.from_numpy(np.repeat(badness[:, None], 3, axis=1)).to(scene.dtype)
    return GaussianScene(scene.means, scene.quats, scene.scales, scene.opacities, ((grey - 0.5) / SH_C0)[:, None, :])


def map_badness(degraded: DegradedMap) -> np.ndarray:
    """``[M]`` badness of each Gaussian of the degraded map: its ground-truth Gaussian's badness, 1 for floaters."""
    floaters = degraded.labels == LABEL_FLOATER
    badness = np.concatenate([degraded.gt_badness[degraded.gt_kept], np.ones(int(floaters.sum()))])
    if len(badness) != len(degraded.scene) or not floaters[int(degraded.gt_kept.sum()):].all():
        raise ValueError("degraded map is not laid out as degrade_map writes it (kept ground truth, then floaters)")
    return badness


@torch.no_grad()
def render_degradation(degraded: DegradedMap, renderer: Renderer, camera: Camera, cam_from_world: torch.Tensor) -> dict[str, torch.Tensor]:
    """Where the map's render at ``cam_from_world`` (``[4, 4]`` or ``[B, 4, 4]``) is wrong, per pixel.

    Returns ``[..., H, W]`` maps in [0, 1]: ``"floater"``, the share of the pixel's colour that
    floaters contribute (their accumulated weight), and ``"badness"``, the alpha-weighted badness
    of the map's surfaces behind them (floaters left out; 0 where nothing is rendered).
    """
    scene = degraded.scene
    floaters = torch.from_numpy(degraded.labels == LABEL_FLOATER)
    surface_badness = np.where(degraded.labels == LABEL_FLOATER, 0.0, map_badness(degraded))
    floater_scene = _badness_scene(scene, floaters.double().numpy())
    surfaces = _badness_scene(scene, surface_badness)
    surfaces = GaussianScene(surfaces.means, surfaces.quats, surfaces.scales, torch.where(floaters, 0.0, scene.opacities), surfaces.sh)
    poses = cam_from_world.to(scene.dtype)
    floater = renderer.render(floater_scene, camera, poses).rgb[..., 0]
    out = renderer.render(surfaces, camera, poses)
    badness = torch.where(out.alpha > 1e-3, out.rgb[..., 0] / out.alpha.clamp_min(1e-3), torch.zeros_like(out.alpha))
    return {"floater": floater.clamp(0.0, 1.0), "badness": badness.clamp(0.0, 1.0)}


def _write_colmap(out_dir: Path, camera: Camera, names: list[str], poses: torch.Tensor, scene: GaussianScene, rng: np.random.Generator) -> None:
    from ...io.colmap import ColmapCamera, ColmapImage, ColmapPoint3D, write_model

    cameras = {1: ColmapCamera(1, "PINHOLE", camera.width, camera.height, np.array([camera.fx, camera.fy, camera.cx, camera.cy]))}
    images = {}
    for image_id, (name, pose) in enumerate(zip(names, poses), start=1):
        qvec, tvec = pose_to_qvec_tvec(pose)
        images[image_id] = ColmapImage(image_id, np.array(qvec), np.array(tvec), 1, name)
    # A sparse cloud as SfM would give (no tracks: poses are known, nothing was matched).
    pick = np.sort(rng.choice(len(scene), size=min(len(scene), 5000), replace=False))
    xyz = scene.means[pick].double().numpy()
    rgb = np.clip(np.round((scene.sh[pick, 0].double().numpy() * SH_C0 + 0.5) * 255), 0, 255).astype(np.uint8)
    empty = np.zeros(0, dtype=np.int32)
    points = {k + 1: ColmapPoint3D(k + 1, xyz[k], rgb[k], 0.0, empty, empty) for k in range(len(pick))}
    write_model(out_dir / "sparse" / "0", cameras, images, points, ext=".bin")


@dataclass
class SyntheticScenes:
    """Everything of a dataset except its images: flight, ground truth, map, random streams."""

    camera: Camera
    cam_from_world: torch.Tensor  # [F, 4, 4] float64
    bounds: tuple[float, float, float, float]
    city: City
    degraded: DegradedMap
    rng_photo: np.random.Generator  # query photometry (used while rendering)
    rng_colmap: np.random.Generator  # sparse points of the COLMAP model


def plan_scenes(params: SyntheticUAVParams) -> SyntheticScenes:
    """Flight, ground-truth city and degraded map of ``params`` (deterministic for ``params.seed``:
    each part draws from its own stream spawned from the seed)."""
    params.validate()
    rng_flight, rng_city, rng_map, rng_photo, rng_colmap = (np.random.default_rng(s) for s in np.random.SeedSequence(params.seed).spawn(5))
    camera = flight_camera(params)
    poses = plan_flight(params, rng_flight)  # [F, 4, 4]
    bounds = scene_bounds(params, camera, poses)
    city = build_city(params, bounds, rng_city)
    query_ids = [i for i in range(len(poses)) if is_query_frame(i, params)]
    centres = place_bad_regions(params, camera, poses[query_ids], bounds, rng_map)
    degraded = degrade_map(city, params, centres, rng_map)
    return SyntheticScenes(camera, poses, bounds, city, degraded, rng_photo, rng_colmap)


def generate_synthetic_uav(
    params: SyntheticUAVParams | dict[str, Any], out_dir: str | Path, renderer: Renderer | None = None, preset: str | None = None
) -> Path:
    """Generate the dataset described by ``params`` into ``out_dir`` (created); returns ``out_dir``.

    Deterministic for ``params.seed``: every random choice comes from streams spawned from it.
    ``renderer`` renders the images (default: the built-in ``torch`` renderer, default options).
    """
    if isinstance(params, dict):
        params = SyntheticUAVParams(**params)
    out_dir = Path(out_dir)
    (out_dir / "images").mkdir(parents=True, exist_ok=True)
    renderer = renderer or _default_renderer()
    timings: dict[str, float] = {}
    start = time.perf_counter()

    scenes = plan_scenes(params)
    camera, poses, city, degraded = scenes.camera, scenes.cam_from_world, scenes.city, scenes.degraded
    rng_photo, rng_colmap = scenes.rng_photo, scenes.rng_colmap
    timings["scene_and_map"] = time.perf_counter() - start

    t = time.perf_counter()
    names = [frame_name(i, is_query_frame(i, params)) for i in range(len(poses))]
    badness_scene = _badness_scene(city.scene, degraded.gt_badness)
    coverage_camera = camera.scaled(0.5)
    from ...io.images import write_image

    query_ids = [i for i in range(len(poses)) if is_query_frame(i, params)]
    # Share of each query's (half-resolution) image that shows clearly degraded surfaces.
    with _single_threaded():
        badness = _render_rgb(renderer, badness_scene, coverage_camera, poses[query_ids])[..., 0]  # [Q, h, w]
        images = _render_rgb(renderer, city.scene, camera, poses)  # [F, H, W, 3]
    coverage = (badness > BADNESS_VISIBLE).reshape(len(query_ids), -1).mean(1)
    queries: dict[str, dict[str, Any]] = {}
    for i, (name, image) in enumerate(zip(names, images)):
        if not is_query_frame(i, params):
            write_image(out_dir / "images" / name, image)
            continue
        query_image, change = photometric_variation(image, params, rng_photo)
        write_image(out_dir / "images" / name, query_image, jpeg_quality=change.jpeg_quality)
        queries[name] = {"degraded_fraction": round(float(coverage[query_ids.index(i)]), 6), "photometric": vars(change)}
    timings["render"] = time.perf_counter() - t

    flags = flag_challenging(np.array([q["degraded_fraction"] for q in queries.values()]), params.challenging_fraction)
    for (name, q), flag in zip(queries.items(), flags):
        q["challenging"] = bool(flag)

    t = time.perf_counter()
    from ...io.ply import write_ply

    write_ply(out_dir / "gt_map.ply", city.scene)
    write_ply(out_dir / "map.ply", degraded.scene)
    _write_colmap(out_dir, camera, names, poses, city.scene, rng_colmap)
    timings["write"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - start

    meta = {
        "generator": "lsgsfw.data.synthetic_uav",
        "generator_version": GENERATOR_VERSION,
        "preset": preset,
        "params_hash": params.cache_hash(),
        "params": params.to_dict(),
        "units": "metres",
        "camera": {"model": "PINHOLE", "width": camera.width, "height": camera.height, "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy},
        "frames": [{"name": n, "role": "query" if is_query_frame(i, params) else "database"} for i, n in enumerate(names)],
        "queries": queries,
        "num_challenging": int(flags.sum()),
        "gaussians": {
            "gt": len(city.scene),
            "map": len(degraded.scene),
            "gt_by_label": {LABEL_NAMES[k]: int((city.labels == k).sum()) for k in range(len(LABEL_NAMES))},
            "spacing_m": city.spacing,
        },
        "map_degradation": {**degraded.stats, "bad_region_centres": degraded.region_centres.round(3).tolist(), "bad_region_radius": degraded.region_radius},
        "layout": jsonable(city.layout.summary()),
        "renderer": _renderer_info(renderer),
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }
    (out_dir / META_FILE).write_text(json.dumps(meta, indent=1))
    return out_dir


def _renderer_info(renderer: Renderer) -> dict[str, Any]:
    """Which renderer made the images, with its options (provenance; not part of the cache key)."""
    cfg = getattr(renderer, "cfg", None)
    config = dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type) else {}
    return {"class": f"{type(renderer).__module__}.{type(renderer).__qualname__}", "config": jsonable(config)}
