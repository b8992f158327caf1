"""A procedural city block made of Gaussians lying on surfaces.

:func:`plan_city` lays out roads, blocks (buildings, parking lots, parks), buildings with roof
equipment, trees and cars inside a rectangle; :func:`build_city` covers every surface with
small flat Gaussians at one common spacing (chosen so that the total is about
``params.num_gaussians``), colours them with the procedural textures of :mod:`.textures`, and bakes
sun shading and cast shadows into the colours (the scene has SH degree 0), then lifts each
Gaussian off its surface by ``params.surface_roughness`` spacings (std, along the normal): exactly
coplanar overlapping splats would be composited in an order set by the camera's attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from ...geometry import rotmat_to_quat
from ...types import GaussianScene
from . import textures as tex
from .noise import fbm, hash_ints
from .presets import SyntheticUAVParams

SH_C0 = 0.28209479177387814

# Per-Gaussian labels (kept in the metadata and used by the degradation and the tests).
LABEL_GROUND, LABEL_WALL, LABEL_ROOF, LABEL_TREE, LABEL_CAR, LABEL_ROOF_BOX, LABEL_FLOATER = range(7)
LABEL_NAMES = ("ground", "wall", "roof", "tree", "car", "roof_box", "floater")

CAR_LENGTH, CAR_WIDTH, CAR_HEIGHT = 4.4, 1.8, 1.45
CAR_MAX_SPACING = 0.35  # cars need a few splats across to read as cars
_CAR_COLOURS = np.array(
    [[0.85, 0.85, 0.86], [0.08, 0.08, 0.09], [0.55, 0.56, 0.58], [0.62, 0.1, 0.08], [0.12, 0.22, 0.5], [0.35, 0.36, 0.38], [0.75, 0.72, 0.62], [0.1, 0.35, 0.2]]
)
_WALL_COLOURS = np.array(
    [[0.78, 0.74, 0.66], [0.66, 0.64, 0.6], [0.86, 0.85, 0.82], [0.6, 0.3, 0.22], [0.72, 0.6, 0.45], [0.5, 0.52, 0.55], [0.8, 0.7, 0.55]]
)
_GLASS_COLOURS = np.array([[0.16, 0.22, 0.3], [0.12, 0.25, 0.28], [0.2, 0.22, 0.25], [0.22, 0.3, 0.38]])
_TREE_COLOURS = np.array([[0.2, 0.34, 0.12], [0.25, 0.4, 0.15], [0.3, 0.37, 0.13], [0.17, 0.29, 0.14], [0.28, 0.33, 0.1]])


@dataclass
class Building:
    """A box building with a flat roof; footprint ``[x0, x1] x [y0, y1]``, ``height`` metres."""

    x0: float
    y0: float
    x1: float
    y1: float
    height: float
    seed: int
    facade: int
    roof: int
    wall_colour: np.ndarray
    glass_colour: np.ndarray
    accent_colour: np.ndarray
    floor_height: float
    window_pitch: float
    window_width: float
    window_height: float
    solar: tuple[float, float, float, float] | None = None  # panel array on the roof

    @property
    def footprint_area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)


@dataclass
class Box:
    """An axis-aligned box (roof equipment); ``colour`` its metal albedo."""

    lo: np.ndarray  # [3]
    hi: np.ndarray  # [3]
    colour: np.ndarray  # [3]


@dataclass
class CityLayout:
    """Everything the textures and the sampler need to know about the city."""

    seed: int
    bounds: tuple[float, float, float, float]  # x0, y0, x1, y1 of the ground
    road_width: float
    sidewalk_width: float
    road_x: np.ndarray  # [Rx] sorted centre lines of north-south roads
    road_y: np.ndarray  # [Ry] sorted centre lines of east-west roads
    block_kinds: np.ndarray  # [Rx + 1, Ry + 1] BLOCK_* of each block
    block_lo_x: np.ndarray  # [Rx + 1] block interior (inside the sidewalks)
    block_hi_x: np.ndarray
    block_lo_y: np.ndarray  # [Ry + 1]
    block_hi_y: np.ndarray
    buildings: list[Building] = field(default_factory=list)
    roof_boxes: list[Box] = field(default_factory=list)
    trees: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))  # [T, 7]: x, y, trunk, radius, r, g, b
    cars: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # [C, 6]: x, y, yaw, r, g, b

    def summary(self) -> dict:
        kinds = self.block_kinds.ravel().tolist()
        return {
            "bounds": list(self.bounds),
            "roads": {"x": self.road_x.tolist(), "y": self.road_y.tolist()},
            "blocks": {name: kinds.count(k) for name, k in (("buildings", 0), ("parking", 1), ("park", 2))},
            "buildings": len(self.buildings),
            "building_heights": [round(b.height, 2) for b in self.buildings],
            "roof_boxes": len(self.roof_boxes),
            "trees": int(len(self.trees)),
            "cars": int(len(self.cars)),
        }


# --- layout ---------------------------------------------------------------------------------


def _road_lines(lo: float, hi: float, block: float, rng: np.random.Generator) -> np.ndarray:
    """Road centre lines across ``[lo, hi]``: one every ``block`` metres, at least one."""
    start = lo + rng.uniform(0.3, 0.7) * min(block, hi - lo)
    lines = np.arange(start, hi, block)
    return lines + rng.uniform(-0.08, 0.08, len(lines)) * block


def _block_intervals(lines: np.ndarray, lo: float, hi: float, reserve: float) -> tuple[np.ndarray, np.ndarray]:
    """Interiors ``[B]`` of the blocks between road lines (``reserve``: half road + sidewalk)."""
    starts = np.concatenate([[lo - 50.0], lines + reserve])
    ends = np.concatenate([lines - reserve, [hi + 50.0]])
    return starts, ends


def _dist_to_rect(x: float, y: float, b: Building) -> float:
    dx = max(b.x0 - x, 0.0, x - b.x1)
    dy = max(b.y0 - y, 0.0, y - b.y1)
    return math.hypot(dx, dy)


def _split_lots(rect: tuple[float, float, float, float], rng: np.random.Generator, depth: int = 0) -> list[tuple[float, float, float, float]]:
    """Recursively split a block into building lots separated by 3 m alleys."""
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    if depth >= 3 or max(w, h) < 22.0:
        return [rect]
    f = rng.uniform(0.38, 0.62)
    if w >= h:
        cut = x0 + f * w
        return _split_lots((x0, y0, cut - 1.5, y1), rng, depth + 1) + _split_lots((cut + 1.5, y0, x1, y1), rng, depth + 1)
    cut = y0 + f * h
    return _split_lots((x0, y0, x1, cut - 1.5), rng, depth + 1) + _split_lots((x0, cut + 1.5, x1, y1), rng, depth + 1)


def _make_building(lot: tuple[float, float, float, float], max_height: float, params: SyntheticUAVParams, rng: np.random.Generator, index: int) -> Building | None:
    x0, y0, x1, y1 = lot
    inset = rng.uniform(0.5, 2.5, 4)
    bx0, by0, bx1, by1 = x0 + inset[0], y0 + inset[1], x1 - inset[2], y1 - inset[3]
    if bx1 - bx0 < 7.0 or by1 - by0 < 7.0:
        return None
    height = params.min_building_height + (max_height - params.min_building_height) * rng.uniform() ** 1.4
    facade = int(rng.integers(3))
    wall = _WALL_COLOURS[rng.integers(len(_WALL_COLOURS))] * rng.uniform(0.9, 1.1)
    if facade == tex.FACADE_BRICK:
        wall = np.array([0.58, 0.28, 0.2]) * rng.uniform(0.85, 1.15)
    pitch = rng.uniform(2.4, 3.4)
    building = Building(
        bx0, by0, bx1, by1, height,
        seed=int(params.seed * 1000 + index),
        facade=facade,
        roof=int(rng.choice(3, p=[0.5, 0.35, 0.15])),
        wall_colour=np.clip(wall, 0.05, 0.95),
        glass_colour=_GLASS_COLOURS[rng.integers(len(_GLASS_COLOURS))],
        accent_colour=np.clip(rng.uniform(0.15, 0.8, 3), 0, 1),
        floor_height=rng.uniform(3.0, 3.6),
        window_pitch=pitch,
        window_width=pitch * rng.uniform(0.4, 0.65),
        window_height=rng.uniform(1.3, 1.8),
    )
    if rng.uniform() < 0.4 and building.footprint_area > 150:
        w, d = bx1 - bx0, by1 - by0
        sx0 = bx0 + rng.uniform(0.15, 0.3) * w
        sy0 = by0 + rng.uniform(0.15, 0.3) * d
        building.solar = (sx0, sy0, sx0 + rng.uniform(0.3, 0.5) * w, sy0 + rng.uniform(0.3, 0.5) * d)
    return building


def _roof_equipment(building: Building, rng: np.random.Generator) -> list[Box]:
    boxes = []
    count = int(rng.integers(1, 2 + int(building.footprint_area // 80)))
    for _ in range(min(count, 8)):
        size = rng.uniform([1.2, 1.2, 0.8], [3.5, 3.5, 2.0])
        x = rng.uniform(building.x0 + 1.0, building.x1 - 1.0 - size[0])
        y = rng.uniform(building.y0 + 1.0, building.y1 - 1.0 - size[1])
        if building.x1 - building.x0 < size[0] + 2 or building.y1 - building.y0 < size[1] + 2:
            continue
        lo = np.array([x, y, building.height])
        boxes.append(Box(lo, lo + size, np.array([0.72, 0.73, 0.75]) * rng.uniform(0.8, 1.1)))
    return boxes


def _block_kinds(shape: tuple[int, int], params: SyntheticUAVParams, rng: np.random.Generator) -> np.ndarray:
    """Kinds of all blocks; with four or more blocks each kind appears at least once."""
    count = shape[0] * shape[1]
    p_build = max(0.0, 1.0 - params.park_probability - params.parking_probability)
    kinds = rng.choice(3, size=count, p=[p_build, params.parking_probability, params.park_probability])
    if count >= 4:
        order = rng.permutation(count)
        kinds[order[:3]] = rng.permutation(3)
        kinds[order[3]] = tex.BLOCK_BUILDINGS
    return kinds.reshape(shape)


def _parking_cars(lo: tuple[float, float], hi: tuple[float, float], params: SyntheticUAVParams, rng: np.random.Generator) -> list[np.ndarray]:
    x0, y0 = lo[0] + tex.PARKING_INSET, lo[1] + tex.PARKING_INSET
    x1, y1 = hi[0] - tex.PARKING_INSET, hi[1] - tex.PARKING_INSET
    period = 2 * tex.STALL_DEPTH + tex.AISLE_WIDTH
    cars = []
    row_starts = []
    for base in np.arange(0.0, y1 - y0, period):
        row_starts += [base, base + tex.STALL_DEPTH + tex.AISLE_WIDTH]
    for row in row_starts:
        cy = y0 + row + tex.STALL_DEPTH / 2
        if cy + tex.STALL_DEPTH / 2 > y1:
            continue
        for cx in x0 + (np.arange(int((x1 - x0) // tex.STALL_WIDTH)) + 0.5) * tex.STALL_WIDTH:
            if rng.uniform() < params.car_density:
                yaw = math.pi / 2 + (math.pi if rng.uniform() < 0.5 else 0.0) + rng.normal(0, 0.03)
                colour = _CAR_COLOURS[rng.integers(len(_CAR_COLOURS))] * rng.uniform(0.9, 1.1)
                cars.append(np.array([cx + rng.normal(0, 0.08), cy + rng.normal(0, 0.15), yaw, *colour]))
    return cars


def _road_cars(layout: CityLayout, rng: np.random.Generator) -> list[np.ndarray]:
    x0, y0, x1, y1 = layout.bounds
    half = layout.road_width / 2
    cars = []
    for axis, lines, lo, hi, cross in ((0, layout.road_y, x0, x1, layout.road_x), (1, layout.road_x, y0, y1, layout.road_y)):
        for line in lines:
            for lateral in (-4.1, -1.4, 1.4, 4.1):
                for along in rng.uniform(lo, hi, rng.poisson(0.012 * (hi - lo))):
                    if len(cross) and np.min(np.abs(cross - along)) < half + 6.0:
                        continue
                    yaw = (0.0 if lateral < 0 else math.pi) + (math.pi / 2 if axis == 1 else 0.0)
                    colour = _CAR_COLOURS[rng.integers(len(_CAR_COLOURS))] * rng.uniform(0.9, 1.1)
                    x, y = (along, line + lateral) if axis == 0 else (line + lateral, along)
                    cars.append(np.array([x, y, yaw, *colour]))
    return cars


def _tree(x: float, y: float, rng: np.random.Generator, radius: tuple[float, float]) -> np.ndarray:
    colour = _TREE_COLOURS[rng.integers(len(_TREE_COLOURS))] * rng.uniform(0.85, 1.15)
    return np.array([x, y, rng.uniform(2.2, 4.0), rng.uniform(*radius), *colour])


def plan_city(params: SyntheticUAVParams, bounds: tuple[float, float, float, float], rng: np.random.Generator) -> CityLayout:
    """Lay out roads, blocks, buildings, roof equipment, trees and cars inside ``bounds``."""
    x0, y0, x1, y1 = bounds
    reserve = params.road_width / 2 + params.sidewalk_width
    road_x = _road_lines(x0, x1, params.block_size, rng)
    road_y = _road_lines(y0, y1, params.block_size, rng)
    lo_x, hi_x = _block_intervals(road_x, x0, x1, reserve)
    lo_y, hi_y = _block_intervals(road_y, y0, y1, reserve)
    kinds = _block_kinds((len(lo_x), len(lo_y)), params, rng)
    layout = CityLayout(params.seed, bounds, params.road_width, params.sidewalk_width, road_x, road_y, kinds, lo_x, hi_x, lo_y, hi_y)

    max_height = max(params.min_building_height + 1.0, min(params.max_building_height, params.altitude - 12.0))
    cars, trees = [], []
    for i in range(len(lo_x)):
        for j in range(len(lo_y)):
            # Clip the block to the ground so nothing hangs over its edge.
            bx0, bx1 = max(lo_x[i], x0 + 1.0), min(hi_x[i], x1 - 1.0)
            by0, by1 = max(lo_y[j], y0 + 1.0), min(hi_y[j], y1 - 1.0)
            if bx1 - bx0 < 4.0 or by1 - by0 < 4.0:
                continue
            if kinds[i, j] == tex.BLOCK_BUILDINGS:
                for lot in _split_lots((bx0 + 1.0, by0 + 1.0, bx1 - 1.0, by1 - 1.0), rng):
                    if rng.uniform() < 0.12:
                        continue  # an empty lot: paving and lawn
                    building = _make_building(lot, max_height, params, rng, len(layout.buildings))
                    if building is not None:
                        layout.buildings.append(building)
                        layout.roof_boxes += _roof_equipment(building, rng)
            elif kinds[i, j] == tex.BLOCK_PARKING:
                cars += _parking_cars((lo_x[i], lo_y[j]), (hi_x[i], hi_y[j]), params, rng)
                cars = [c for c in cars if x0 + 3 < c[0] < x1 - 3 and y0 + 3 < c[1] < y1 - 3]
            else:
                area = (bx1 - bx0) * (by1 - by0)
                for _ in range(int(2 * area / 100 * params.trees_per_100m2)):
                    x, y = rng.uniform(bx0 + 2, bx1 - 2), rng.uniform(by0 + 2, by1 - 2)
                    if all(math.hypot(x - t[0], y - t[1]) > 4.5 for t in trees):
                        trees.append(_tree(x, y, rng, (2.0, 3.8)))
                    if len(trees) and sum(1 for t in trees if bx0 <= t[0] <= bx1 and by0 <= t[1] <= by1) >= area / 100 * params.trees_per_100m2:
                        break
            if kinds[i, j] != tex.BLOCK_PARK:  # street trees along the block's edge
                for edge_pts in _street_tree_positions(bx0, by0, bx1, by1):
                    x, y = edge_pts
                    if rng.uniform() < 0.6 and all(_dist_to_rect(x, y, b) > 3.2 for b in layout.buildings):
                        if all(math.hypot(x - t[0], y - t[1]) > 4.0 for t in trees):
                            trees.append(_tree(x, y, rng, (1.6, 2.8)))
    cars += _road_cars(layout, rng)
    layout.cars = np.array(cars) if cars else np.zeros((0, 6))
    layout.trees = np.array(trees) if trees else np.zeros((0, 7))
    return layout


def _street_tree_positions(x0: float, y0: float, x1: float, y1: float, spacing: float = 11.0, inset: float = 1.3) -> list[tuple[float, float]]:
    points = []
    for x in np.arange(x0 + 4.0, x1 - 4.0, spacing):
        points += [(x, y0 + inset), (x, y1 - inset)]
    for y in np.arange(y0 + 4.0, y1 - 4.0, spacing):
        points += [(x0 + inset, y), (x1 - inset, y)]
    return points


# --- Gaussians on surfaces --------------------------------------------------------------------


@dataclass
class SurfelBatch:
    """Flat Gaussians (numpy, float64) before conversion to a GaussianScene."""

    means: np.ndarray  # [n, 3]
    frames: np.ndarray  # [n, 3, 3] columns: tangent u, tangent v, normal
    scales: np.ndarray  # [n, 3] along the frame's columns
    colours: np.ndarray  # [n, 3] albedo, shading applied later
    opacities: np.ndarray  # [n]
    labels: np.ndarray  # [n] uint8 LABEL_*
    owner: np.ndarray  # [n] int: tree index for tree Gaussians (no self-shadow), else -1

    @staticmethod
    def concat(batches: list["SurfelBatch"]) -> "SurfelBatch":
        return SurfelBatch(*(np.concatenate([getattr(b, f) for b in batches]) for f in ("means", "frames", "scales", "colours", "opacities", "labels", "owner")))


def _rect_grid(size_u: float, size_v: float, spacing: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Jittered cell centres (u, v) covering a ``size_u x size_v`` rectangle, and the cell size."""
    nu, nv = max(1, round(size_u / spacing)), max(1, round(size_v / spacing))
    cu, cv = size_u / nu, size_v / nv
    uu, vv = np.meshgrid((np.arange(nu) + 0.5) * cu, (np.arange(nv) + 0.5) * cv, indexing="ij")
    u = uu.ravel() + rng.uniform(-0.3, 0.3, uu.size) * cu
    v = vv.ravel() + rng.uniform(-0.3, 0.3, vv.size) * cv
    return u, v, cu, cv


def _flat_frames(u_axis: np.ndarray, v_axis: np.ndarray, normal: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``[n, 3, 3]`` frames with a random in-plane rotation (the splats are not all aligned)."""
    angle = rng.uniform(-0.5, 0.5, n)
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    tu = c * u_axis + s * v_axis
    tv = -s * u_axis + c * v_axis
    return np.stack([tu, tv, np.broadcast_to(normal, (n, 3))], axis=-1)


def _flat_scales(cu: float, cv: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """Disc scales ``[n, 3]``: std ~0.6 of the cell in the plane (no holes), thin along the normal."""
    jitter = np.exp(rng.normal(0.0, 0.12, (n, 2)))
    thin = 0.04 * min(cu, cv)
    return np.column_stack([0.62 * cu * jitter[:, 0], 0.62 * cv * jitter[:, 1], np.full(n, thin)])


def sample_rectangle(
    origin: np.ndarray, u_axis: np.ndarray, v_axis: np.ndarray, size_u: float, size_v: float, spacing: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Flat Gaussians on a rectangle: means ``[n, 3]``, local u ``[n]``, v ``[n]``, frames ``[n, 3, 3]``, scales ``[n, 3]``."""
    u, v, cu, cv = _rect_grid(size_u, size_v, spacing, rng)
    means = origin + u[:, None] * u_axis + v[:, None] * v_axis
    normal = np.cross(u_axis, v_axis)
    frames = _flat_frames(u_axis, v_axis, normal, len(u), rng)
    return means, u, v, frames, _flat_scales(cu, cv, len(u), rng)


def _batch(means, frames, scales, colours, label: int, opacity: tuple[float, float], rng: np.random.Generator, owner: np.ndarray | None = None) -> SurfelBatch:
    n = len(means)
    return SurfelBatch(
        means, frames, scales, np.clip(colours, 0.0, 1.0), rng.uniform(*opacity, n), np.full(n, label, dtype=np.uint8),
        np.full(n, -1, dtype=np.int64) if owner is None else owner,
    )


def _supersampled(albedo, x: np.ndarray, y: np.ndarray, radius: float) -> np.ndarray:
    """Average of ``albedo`` at 4 points around each (x, y): a splat shows its area's mean colour."""
    offsets = ((-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5))
    return sum(albedo(x + ox * radius, y + oy * radius) for ox, oy in offsets) / 4.0


def _ground(layout: CityLayout, spacing: float, rng: np.random.Generator) -> SurfelBatch:
    x0, y0, x1, y1 = layout.bounds
    means, u, v, frames, scales = sample_rectangle(np.array([x0, y0, 0.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), x1 - x0, y1 - y0, spacing, rng)
    keep = np.ones(len(means), dtype=bool)
    for b in layout.buildings:  # no ground under buildings
        keep &= ~((means[:, 0] > b.x0 + 0.05) & (means[:, 0] < b.x1 - 0.05) & (means[:, 1] > b.y0 + 0.05) & (means[:, 1] < b.y1 - 0.05))
    means, frames, scales = means[keep], frames[keep], scales[keep]
    colours = _supersampled(lambda x, y: tex.ground_albedo(x, y, layout), means[:, 0], means[:, 1], spacing * 0.5)
    return _batch(means, frames, scales, colours, LABEL_GROUND, (0.96, 1.0), rng)


def _buildings(layout: CityLayout, spacing: float, wall_density: float, rng: np.random.Generator) -> list[SurfelBatch]:
    batches = []
    wall_spacing = spacing / math.sqrt(max(wall_density, 1e-3))
    up = np.array([0.0, 0.0, 1.0])
    for b in layout.buildings:
        corners = [np.array([b.x0, b.y0, 0.0]), np.array([b.x1, b.y0, 0.0]), np.array([b.x1, b.y1, 0.0]), np.array([b.x0, b.y1, 0.0])]
        for wall in range(4):
            start, end = corners[wall], corners[(wall + 1) % 4]
            length = float(np.linalg.norm(end - start))
            along = (end - start) / length
            # Corners run counter-clockwise, so u (along) x v (up) points out of the building.
            means, u, v, frames, scales = sample_rectangle(start, along, up, length, b.height, wall_spacing, rng)
            colours = tex.facade_albedo(u, v, b, wall)
            batches.append(_batch(means, frames, scales, colours, LABEL_WALL, (0.96, 1.0), rng))
        means, u, v, frames, scales = sample_rectangle(np.array([b.x0, b.y0, b.height]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), b.x1 - b.x0, b.y1 - b.y0, spacing, rng)
        colours = _supersampled(lambda x, y: tex.roof_albedo(x, y, b), means[:, 0], means[:, 1], spacing * 0.5)
        batches.append(_batch(means, frames, scales, colours, LABEL_ROOF, (0.96, 1.0), rng))
    return batches


def _box_surfaces(lo: np.ndarray, hi: np.ndarray, spacing: float, rng: np.random.Generator):
    """Gaussians on the top and four sides of a box: yields (means, u, v, frames, scales, face)."""
    size = hi - lo
    ex, ey, ez = np.eye(3)
    faces = [
        (np.array([lo[0], lo[1], hi[2]]), ex, ey, size[0], size[1], "top"),
        (np.array([lo[0], lo[1], lo[2]]), ex, ez, size[0], size[2], "side_x"),  # y = lo, outward -y
        (np.array([hi[0], lo[1], lo[2]]), ey, ez, size[1], size[2], "side_y"),  # x = hi, outward +x
        (np.array([hi[0], hi[1], lo[2]]), -ex, ez, size[0], size[2], "side_x"),  # y = hi, outward +y
        (np.array([lo[0], hi[1], lo[2]]), -ey, ez, size[1], size[2], "side_y"),  # x = lo, outward -x
    ]
    for origin, ua, va, su, sv, face in faces:
        yield (*sample_rectangle(origin, ua, va, su, sv, spacing, rng), face)


def _roof_boxes(layout: CityLayout, spacing: float, rng: np.random.Generator) -> list[SurfelBatch]:
    batches = []
    for k, box in enumerate(layout.roof_boxes):
        for means, u, v, frames, scales, face in _box_surfaces(box.lo, box.hi, spacing * 0.8, rng):
            tone = 1.0 + 0.15 * (hash_ints(np.floor(u / 0.3).astype(np.int64), np.full(len(u), k), seed=layout.seed + 70) - 0.5)
            if face != "top":
                tone = tone * np.where(np.mod(u, 0.5) < 0.12, 0.75, 1.0)  # louvres
            batches.append(_batch(means, frames, scales, box.colour[None, :] * tone[:, None], LABEL_ROOF_BOX, (0.96, 1.0), rng))
    return batches


def _cars(layout: CityLayout, spacing: float, rng: np.random.Generator) -> list[SurfelBatch]:
    batches = []
    car_spacing = min(spacing, CAR_MAX_SPACING)
    half = np.array([CAR_LENGTH / 2, CAR_WIDTH / 2])
    for x, y, yaw, *colour in layout.cars:
        body = np.array(colour)
        lo = np.array([-half[0], -half[1], 0.0])
        hi = np.array([half[0], half[1], CAR_HEIGHT])
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        for means, u, v, frames, scales, face in _box_surfaces(lo, hi, car_spacing, rng):
            local = means
            if face == "top":
                along = local[:, 0] / CAR_LENGTH + 0.5  # 0 rear .. 1 front
                glass = ((along > 0.55) & (along < 0.75)) | ((along > 0.12) & (along < 0.25))
            else:
                z = local[:, 2]
                glass = (z > 0.95) & (z < 1.35)
                tyre = z < 0.55
            colour_pts = np.broadcast_to(body, (len(local), 3)).copy()
            colour_pts[glass] = np.array([0.08, 0.1, 0.13])
            if face != "top":
                colour_pts[tyre] = np.array([0.05, 0.05, 0.05])
            world = local @ rot.T + np.array([x, y, 0.0])
            frames_w = np.einsum("ij,njk->nik", rot, frames)
            batches.append(_batch(world, frames_w, scales, colour_pts, LABEL_CAR, (0.96, 1.0), rng))
    return batches


def _tree_surfaces(layout: CityLayout, spacing: float, rng: np.random.Generator) -> list[SurfelBatch]:
    batches = []
    for k, (x, y, trunk, radius, *colour) in enumerate(layout.trees):
        radii = np.array([radius, radius, 0.8 * radius])
        area = 4 * math.pi * radius * radius * 0.87
        n = max(12, int(area / (spacing * spacing)))
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        bumps = 1.0 + 0.35 * fbm(d[:, 0] * 2.0 + 17 * k, d[:, 1] * 2.0 + 3.0 * d[:, 2], 1.0, 2, layout.seed + 80)  # lumpy crown
        centre = np.array([x, y, trunk + radii[2]])
        means = centre + d * radii * bumps[:, None]
        normal = d / radii
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        helper = np.where(np.abs(normal[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
        tu = np.cross(helper, normal)
        tu /= np.linalg.norm(tu, axis=1, keepdims=True)
        tv = np.cross(normal, tu)
        frames = np.stack([tu, tv, normal], axis=-1)
        size = spacing * np.exp(rng.normal(0.0, 0.2, (n, 1)))
        scales = np.column_stack([0.75 * size[:, 0], 0.75 * size[:, 0], 0.3 * size[:, 0]])
        clumps = 1.0 + 0.6 * fbm(d[:, 0] * 3.0 + 5 * k, d[:, 1] * 3.0 - 2.0 * d[:, 2], 1.5, 2, layout.seed + 81)
        leaf = (0.55 + 0.8 * rng.uniform(size=n)) * clumps  # sunlit and shaded leaves, foliage clumps
        colours = np.array(colour)[None, :] * leaf[:, None] * (0.8 + 0.2 * d[:, 2:3])
        batches.append(_batch(means, frames, scales, colours, LABEL_TREE, (0.85, 1.0), rng, owner=np.full(n, k)))
        # Trunk: two elongated brown Gaussians.
        trunk_means = np.array([[x, y, trunk * 0.3], [x, y, trunk * 0.75]])
        trunk_frames = np.broadcast_to(np.eye(3), (2, 3, 3)).copy()
        trunk_scales = np.array([[0.14, 0.14, trunk * 0.22]] * 2)
        batches.append(_batch(trunk_means, trunk_frames, trunk_scales, np.array([[0.3, 0.22, 0.14]] * 2), LABEL_TREE, (0.95, 1.0), rng, owner=np.full(2, k)))
    return batches


def _grid_count(size_u: float, size_v: float, spacing: float) -> int:
    return max(1, round(size_u / spacing)) * max(1, round(size_v / spacing))


def _box_count(size: np.ndarray, spacing: float) -> int:
    return _grid_count(size[0], size[1], spacing) + 2 * (_grid_count(size[0], size[2], spacing) + _grid_count(size[1], size[2], spacing))


def expected_count(layout: CityLayout, spacing: float, wall_density: float) -> int:
    """Number of Gaussians :func:`build_city` samples at ``spacing`` (mirrors the samplers)."""
    x0, y0, x1, y1 = layout.bounds
    count = _grid_count(x1 - x0, y1 - y0, spacing) - sum(b.footprint_area for b in layout.buildings) / spacing**2
    wall_spacing = spacing / math.sqrt(max(wall_density, 1e-3))
    for b in layout.buildings:
        w, d = b.x1 - b.x0, b.y1 - b.y0
        count += 2 * (_grid_count(w, b.height, wall_spacing) + _grid_count(d, b.height, wall_spacing)) + _grid_count(w, d, spacing)
    count += sum(_box_count(bx.hi - bx.lo, spacing * 0.8) for bx in layout.roof_boxes)
    count += len(layout.cars) * _box_count(np.array([CAR_LENGTH, CAR_WIDTH, CAR_HEIGHT]), min(spacing, CAR_MAX_SPACING))
    for radius in layout.trees[:, 3] if len(layout.trees) else []:
        count += max(12, int(4 * math.pi * radius * radius * 0.87 / spacing**2)) + 2
    return int(count)


def solve_spacing(layout: CityLayout, num_gaussians: int, wall_density: float) -> float:
    """The common splat spacing (metres) that gives about ``num_gaussians`` Gaussians (bisection)."""
    lo, hi = 1e-3, 50.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if expected_count(layout, mid, wall_density) > num_gaussians:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


# --- shading ----------------------------------------------------------------------------------


def sun_direction(params: SyntheticUAVParams) -> np.ndarray:
    az, el = math.radians(params.sun_azimuth_deg), math.radians(params.sun_elevation_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def _ray_box_hits(points: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray, eps: float = 0.05) -> np.ndarray:
    """Boolean ``[n]``: the ray ``points + t * direction`` (t > eps) meets the box."""
    inv = 1.0 / np.where(np.abs(direction) < 1e-12, 1e-12, direction)
    t1 = (lo[None, :] - points) * inv
    t2 = (hi[None, :] - points) * inv
    t_near = np.minimum(t1, t2).max(1)
    t_far = np.maximum(t1, t2).min(1)
    return t_far > np.maximum(t_near, eps)


def _ray_ellipsoid_hits(points: np.ndarray, direction: np.ndarray, centre: np.ndarray, radii: np.ndarray) -> np.ndarray:
    p = (points - centre) / radii
    d = direction / radii
    a = float(d @ d)
    b = 2.0 * (p @ d)
    c = (p * p).sum(1) - 1.0
    disc = b * b - 4 * a * c
    t_far = (-b + np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    return (disc > 0) & (t_far > 0.05)


def cast_shadows(batch: SurfelBatch, layout: CityLayout, sun: np.ndarray) -> np.ndarray:
    """Boolean ``[n]``: the Gaussian's centre sees the sun (no building, box, car or tree in the way)."""
    points = batch.means + 0.02 * batch.frames[:, :, 2]  # off the surface: no self-hit
    lit = np.ones(len(points), dtype=bool)
    order = np.argsort(points[:, 0])
    xs_sorted = points[order, 0]
    reach = 1.0 / max(math.tan(math.asin(min(sun[2], 0.999))), 1e-3)  # horizontal shadow length per metre of height

    def candidates(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Indices of points that may be shaded by an occluder with bounding box [lo, hi]."""
        shift = -sun[:2] / max(np.linalg.norm(sun[:2]), 1e-9) * hi[2] * reach
        bx0, bx1 = min(lo[0], lo[0] + shift[0]), max(hi[0], hi[0] + shift[0])
        by0, by1 = min(lo[1], lo[1] + shift[1]), max(hi[1], hi[1] + shift[1])
        a, b = np.searchsorted(xs_sorted, [bx0, bx1])
        idx = order[a:b]
        return idx[(points[idx, 1] >= by0) & (points[idx, 1] <= by1) & (points[idx, 2] < hi[2])]

    boxes = [(np.array([b.x0, b.y0, 0.0]), np.array([b.x1, b.y1, b.height])) for b in layout.buildings]
    boxes += [(bx.lo, bx.hi) for bx in layout.roof_boxes]
    for x, y, yaw, *_ in layout.cars:  # a car's axis-aligned bound is close enough for its shadow
        ext = np.abs(np.array([math.cos(yaw), math.sin(yaw)])) * CAR_LENGTH / 2 + np.abs(np.array([math.sin(yaw), math.cos(yaw)])) * CAR_WIDTH / 2
        boxes.append((np.array([x - ext[0], y - ext[1], 0.0]), np.array([x + ext[0], y + ext[1], CAR_HEIGHT])))
    for lo, hi in boxes:
        idx = candidates(lo, hi)
        if len(idx):
            lit[idx[_ray_box_hits(points[idx], sun, lo, hi)]] = False
    for k, (x, y, trunk, radius, *_) in enumerate(layout.trees):
        radii = np.array([radius, radius, 0.8 * radius])
        centre = np.array([x, y, trunk + radii[2]])
        idx = candidates(centre - radii, centre + radii)
        idx = idx[batch.owner[idx] != k]
        if len(idx):
            lit[idx[_ray_ellipsoid_hits(points[idx], sun, centre, radii)]] = False
    return lit


def shade(batch: SurfelBatch, layout: CityLayout, sun: np.ndarray, ambient: float = 0.42) -> np.ndarray:
    """Baked colours ``[n, 3]``: albedo x (ambient + diffuse sun when lit), normalised so lit
    ground keeps its albedo."""
    normals = batch.frames[:, :, 2]
    lambert = np.clip(normals @ sun, 0.0, 1.0)
    tree = batch.labels == LABEL_TREE
    lambert[tree] = 0.5 + 0.5 * lambert[tree]  # leaves scatter light: no hard terminator
    lit = cast_shadows(batch, layout, sun)
    diffuse = 1.0 - ambient
    factor = (ambient + diffuse * lambert * lit) / (ambient + diffuse * sun[2])
    return np.clip(batch.colours * factor[:, None], 0.0, 1.0)


# --- assembly -----------------------------------------------------------------------------------


@dataclass
class City:
    """The ground-truth scene: Gaussians, their labels ``[N]`` and the layout they came from."""

    scene: GaussianScene
    labels: np.ndarray
    layout: CityLayout
    spacing: float


def surfels_to_scene(batch: SurfelBatch, colours: np.ndarray) -> GaussianScene:
    """float32 GaussianScene (SH degree 0) from surfels and their final colours ``[n, 3]``."""
    quats = rotmat_to_quat(torch.from_numpy(np.ascontiguousarray(batch.frames)))  # frames are local-to-world rotations
    sh = torch.from_numpy((colours - 0.5) / SH_C0)[:, None, :]
    return GaussianScene(
        means=torch.from_numpy(batch.means),
        quats=quats,
        scales=torch.from_numpy(batch.scales),
        opacities=torch.from_numpy(batch.opacities),
        sh=sh,
    ).to(dtype=torch.float32)


def terrain_height(x: np.ndarray, y: np.ndarray, params: SyntheticUAVParams) -> np.ndarray:
    """Height ``[n]`` of the hills at ``x, y`` ``[n]``: fractal noise within +- terrain_amplitude.

    Everything on the ground is lifted by the height at its own position: walls lean by the
    local slope (a few per cent for gentle hills), which keeps the scene one consistent surface.
    """
    return 2.0 * params.terrain_amplitude * fbm(x, y, 1.0 / params.terrain_wavelength, octaves=3, seed=params.seed + 7919)


def build_city(params: SyntheticUAVParams, bounds: tuple[float, float, float, float], rng: np.random.Generator) -> City:
    """Lay out and sample the city inside ``bounds``; about ``params.num_gaussians`` Gaussians."""
    layout = plan_city(params, bounds, rng)
    spacing = solve_spacing(layout, params.num_gaussians, params.wall_density)
    batches = [_ground(layout, spacing, rng)]
    batches += _buildings(layout, spacing, params.wall_density, rng)
    batches += _roof_boxes(layout, spacing, rng)
    batches += _cars(layout, spacing, rng)
    batches += _tree_surfaces(layout, spacing, rng)
    surfels = SurfelBatch.concat(batches)
    if params.terrain_amplitude > 0:
        surfels.means[:, 2] += terrain_height(surfels.means[:, 0], surfels.means[:, 1], params)
    colours = shade(surfels, layout, sun_direction(params))
    # After shading (the colours are those of the smooth surfaces) and from the end of the city's
    # stream (the layout is that of a world without roughness).
    if params.surface_roughness > 0:
        offsets = rng.normal(0.0, params.surface_roughness * spacing, (len(surfels.means), 1))  # [n, 1]
        surfels.means += offsets * surfels.frames[:, :, 2]
    return City(surfels_to_scene(surfels, colours), surfels.labels, layout, spacing)
