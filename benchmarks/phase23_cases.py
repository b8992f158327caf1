"""Problem sets with known answers for the Phase-2 search and Phase-3 refinement benchmarks.

Sources:

* ``mock``: the MockRenderer's textured plane, random oblique cameras (milliseconds per render).
* ``city``: the synthetic-UAV city (``build_city`` + ``plan_flight`` of a preset) rendered with
  the TorchRenderer; queries are renders of the same map (no photometric gap).
* ``synthetic``: the full benchmark from ``load_synthetic_uav`` (degraded map, real query
  photometry), when that loader is available.
"""

from __future__ import annotations

import math
import os
import platform
import sys
from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np
import torch

from lsgsfw.geometry import camera_center, look_at
from lsgsfw.interfaces import Renderer
from lsgsfw.testing import MockRenderer
from lsgsfw.types import Camera, GaussianScene, SearchProblem


def refiner_overrides(items: list[str]) -> dict[str, Any]:
    """``key=value`` refiner settings as a nested dict, values read as YAML like Hydra's command line
    (3, 0.5, true, [3,4]); dotted keys reach the mask's node (``mask.tau=0.5``)."""
    from omegaconf import OmegaConf

    for item in items:
        if "=" not in item:
            raise SystemExit(f"refiner settings are key=value, got {item!r}")
    return OmegaConf.to_container(OmegaConf.from_dotlist([item.strip() for item in items]))


def phase2_poses(run_dir: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The Phase-2 ``cam_from_world`` ``[4, 4]`` float64 of every query of a run directory that has one."""
    from pathlib import Path

    from lsgsfw.eval.records import load_records
    from lsgsfw.geometry import pose_from_qvec_tvec

    return {r["name"]: pose_from_qvec_tvec(r["phases"]["2"]["qvec"], r["phases"]["2"]["tvec"])
            for r in load_records(Path(run_dir) / "results.jsonl") if "2" in r["phases"]}


def load_run(run_dir: str | os.PathLike):
    """(config, dataset, map, renderer) of a run directory, built from its ``run_config.yaml``."""
    from pathlib import Path

    from omegaconf import OmegaConf

    from lsgsfw.data import load_dataset
    from lsgsfw.plugin import get_plugin_system

    cfg = OmegaConf.load(Path(run_dir) / "run_config.yaml")
    dataset = load_dataset(cfg.dataset)
    return cfg, dataset, dataset.load_scene(), get_plugin_system().registry.create("renderer", cfg.renderer)


def print_machine() -> None:
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"torch {torch.__version__}, threads {torch.get_num_threads()}, load {os.getloadavg()[0]:.2f}")
    print("command:", " ".join([sys.executable, *sys.argv]))


@dataclass
class Query:
    """One query with its ground truth and a reference view (for the search)."""

    name: str
    image: torch.Tensor  # [H, W, 3]
    camera: Camera
    gt_cam_from_world: torch.Tensor  # [4, 4] float64
    ref_cam_from_world: torch.Tensor  # [4, 4] float64
    challenging: bool = False


@dataclass
class World:
    renderer: Renderer
    scene: GaussianScene | None
    queries: list[Query]
    description: str


def mock_world(count: int, seed: int = 0, size: tuple[int, int] = (160, 120)) -> World:
    renderer = MockRenderer()
    rng = np.random.default_rng(seed)
    camera = Camera.from_fxfycxcy(size[0], size[1], 0.9 * size[0], 0.9 * size[0], size[0] / 2, size[1] / 2)
    queries = []
    for index in range(count):
        height = rng.uniform(2.0, 4.0)
        center = torch.tensor([rng.uniform(-1, 1), rng.uniform(-1, 1), height])
        tilt = math.radians(rng.uniform(0, 30))
        heading = rng.uniform(0, 2 * math.pi)
        target = center + torch.tensor([math.cos(heading) * math.sin(tilt), math.sin(heading) * math.sin(tilt), -math.cos(tilt)]) * height
        target[2] = 0.0
        up = torch.tensor([math.cos(heading + 1.0), math.sin(heading + 1.0), 0.0])
        gt = look_at(center, target, up=up)
        ref_center = center + torch.tensor([rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(-0.4, 0.6) * height])
        ref = look_at(ref_center, target, up=up)
        image = renderer.render(None, camera, gt).rgb.float()
        queries.append(Query(f"mock{index:03d}", image, camera, gt, ref))
    return World(renderer, None, queries, f"mock plane, {count} oblique cameras at 2-4 units, {size[0]}x{size[1]}")


def city_world(preset: str, count: int, seed: int = 0) -> World:
    from lsgsfw.data.synthetic_uav.city import build_city
    from lsgsfw.data.synthetic_uav.flight import flight_camera, ground_footprint, plan_flight
    from lsgsfw.data.synthetic_uav.presets import preset_params
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    params = preset_params(preset, seed=seed)
    rng = np.random.default_rng(seed)
    poses = plan_flight(params, rng)
    camera = flight_camera(params)
    footprint = ground_footprint(camera, poses, 3 * params.altitude)
    bounds = (footprint[:, 0].min() - params.margin, footprint[:, 1].min() - params.margin,
              footprint[:, 0].max() + params.margin, footprint[:, 1].max() + params.margin)
    city = build_city(params, bounds, rng)
    renderer = TorchRenderer()
    queries = []
    indices = list(range(1, len(poses) - 1, params.query_every))[:count]
    for index in indices:
        gt = poses[index].double()
        with torch.no_grad():
            image = renderer.render(city.scene, camera, gt.float()).rgb.float()
        queries.append(Query(f"frame{index:03d}", image, camera, gt, poses[index + 1].double()))
    return World(renderer, city.scene, queries, f"synthetic city '{preset}' (clean map = query source), {len(city.scene)} Gaussians, "
                 f"{camera.width}x{camera.height}, altitude {params.altitude} m")


def synthetic_world(preset: str, count: int, cache_dir: str) -> World:
    from omegaconf import OmegaConf

    from lsgsfw.config import SyntheticUAVConfig
    from lsgsfw.data.synthetic_uav import load_synthetic_uav
    from lsgsfw_plugins.renderer_torch import TorchRenderer

    cfg = OmegaConf.structured(SyntheticUAVConfig(preset=preset, cache_dir=cache_dir))
    dataset = load_synthetic_uav(cfg)
    scene = dataset.load_scene()
    database = [v for v in dataset.database if v.cam_from_world is not None]
    centres = torch.stack([camera_center(v.cam_from_world.double()) for v in database])
    queries = []
    for view in dataset.queries[:count]:
        gt = view.cam_from_world.double()
        nearest = int((centres - camera_center(gt)).norm(dim=1).argmin())
        queries.append(Query(view.name, view.load_image(), view.camera, gt, database[nearest].cam_from_world.double(),
                             bool(view.metadata.get("challenging", False))))
    return World(TorchRenderer(), scene, queries, f"synthetic_uav '{preset}' benchmark (degraded map, real query photometry)")


def make_world(source: str, count: int, preset: str, cache_dir: str) -> World:
    if source == "mock":
        return mock_world(count)
    if source == "city":
        return city_world(preset, count)
    if source == "synthetic":
        return synthetic_world(preset, count, cache_dir)
    raise ValueError(f"unknown source {source!r}")


def exact_search_problem(world: World, query: Query, rotation: torch.Tensor | None = None) -> tuple[SearchProblem, float]:
    """The problem with the exact anchor: the map point seen at the query's centre pixel.

    Returns the problem and the true distance |C_gt - P|.
    """
    camera = query.camera
    pixel = torch.tensor([camera.cx, camera.cy], dtype=torch.float64)
    with torch.no_grad():
        gt_render = world.renderer.render(world.scene, camera, query.gt_cam_from_world.float())
        ref_render = world.renderer.render(world.scene, camera, query.ref_cam_from_world.float())
    col, row = int(camera.cx), int(camera.cy)
    z = float(gt_render.depth[row - 1:row + 1, col - 1:col + 1].mean())
    ray_cam = torch.linalg.inv(camera.K) @ torch.tensor([pixel[0], pixel[1], 1.0], dtype=torch.float64)
    R = query.gt_cam_from_world[:3, :3]
    center = camera_center(query.gt_cam_from_world)
    anchor = center + z * (R.T @ ray_cam)
    ref = query.ref_cam_from_world
    anchor_depth = float((ref[:3, :3] @ anchor + ref[:3, 3])[2])
    problem = SearchProblem(query=query.image, camera=camera, query_rotation=R if rotation is None else rotation,
                            query_pixel=pixel, anchor_world=anchor, anchor_depth=anchor_depth, ref_cam_from_world=ref,
                            ref_render=ref_render, ref_camera=camera)
    return problem, float((center - anchor).norm())


def summary(values: list[float]) -> dict[str, Any]:
    array = np.asarray(values, dtype=float)
    return {"median": float(np.median(array)), "mean": float(array.mean()), "max": float(array.max())}


def queries(world: World) -> Iterator[Query]:
    yield from world.queries
