"""The photo world's geometry: the Gaussian world's :class:`CityLayout` as analytic primitives.

:func:`build_photo_scene` turns a layout into

* a terrain heightfield (the presets' hills, bilinear on a 1 m grid; flat z = 0 without hills),
* yaw-rotated boxes: buildings, roof equipment, cars (each lifted rigidly by the terrain at its
  centre and sunk into the ground below, where the Gaussian world bends it with the hill),
* ellipsoids: tree canopies (and markers in tests), capsules: trunks, utility poles, wires,
* horizontal water discs: ponds in park blocks (extras of the photo world, placed clear of trees).

Ponds, poles and wires are drawn from their own random stream, so the layout itself is the one
:func:`plan_city` gives the Gaussian world for the same seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..synthetic_uav import textures as tex
from ..synthetic_uav.city import CAR_HEIGHT, CAR_LENGTH, CAR_WIDTH, CityLayout, terrain_height
from ..synthetic_uav.presets import SyntheticUAVParams
from .params import PhotoWorldParams

# What a primitive is (selects its material).
ROLE_BUILDING, ROLE_ROOF_BOX, ROLE_CAR, ROLE_CANOPY, ROLE_MARKER, ROLE_TRUNK, ROLE_POLE, ROLE_WIRE = range(8)
TERRAIN_CELL = 2.0  # metres between heightfield samples (hills of >= 100 m wavelength: mm-accurate)
TERRAIN_PAD = 250.0  # the heightfield reaches this far beyond the layout (oblique views see far)


@dataclass
class Terrain:
    """Ground height: bilinear samples ``heights [ny, nx]`` from (``x0``, ``y0``) every ``cell`` m
    (this heightfield is the photo world's ground, exactly);
    ``heights is None``: the plane z = 0. Outside the grid the edge value continues."""

    x0: float = 0.0
    y0: float = 0.0
    cell: float = TERRAIN_CELL
    heights: np.ndarray | None = None

    def height_and_gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Height, dh/dx, dh/dy ``[n]`` at ``x, y`` ``[n]`` (the bilinear patch's own derivatives)."""
        if self.heights is None:
            zero = np.zeros(np.shape(x))
            return zero, zero, zero
        ny, nx = self.heights.shape
        fx = np.clip((np.asarray(x) - self.x0) * (1.0 / self.cell), 0.0, nx - 1.000001)
        fy = np.clip((np.asarray(y) - self.y0) * (1.0 / self.cell), 0.0, ny - 1.000001)
        ix, iy = fx.astype(np.int64), fy.astype(np.int64)
        tx, ty = fx - ix, fy - iy
        flat = self.heights.ravel()
        i00 = iy * nx + ix
        h00, h10, h01, h11 = flat[i00], flat[i00 + 1], flat[i00 + nx], flat[i00 + nx + 1]
        bottom = h00 + (h10 - h00) * tx
        top = h01 + (h11 - h01) * tx
        height = bottom + (top - bottom) * ty
        gx = ((h10 - h00) * (1 - ty) + (h11 - h01) * ty) * (1.0 / self.cell)
        gy = (top - bottom) * (1.0 / self.cell)
        return height, gx, gy

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``[n]`` ground height at ``x, y`` ``[n]``."""
        return self.height_and_gradient(x, y)[0]

    def gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) ``[n]``."""
        return self.height_and_gradient(x, y)[1:]

    @property
    def z_range(self) -> tuple[float, float]:
        if self.heights is None:
            return 0.0, 0.0
        return float(self.heights.min()), float(self.heights.max())


@dataclass
class Boxes:
    """Boxes rotated by ``yaw`` about z: centre ``[B, 2]``, half extents ``[B, 2]`` (local x, y),
    ``z0, z1 [B]``; ``role [B]``, ``index [B]`` (into the layout's list of that role),
    ``colour [B, 3]`` (albedo where the role has no texture)."""

    centre: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    half: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z1: np.ndarray = field(default_factory=lambda: np.zeros(0))
    role: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    colour: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __len__(self) -> int:
        return len(self.yaw)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World bounds ``lo, hi [B, 3]``."""
        c, s = np.abs(np.cos(self.yaw)), np.abs(np.sin(self.yaw))
        ext = np.column_stack([c * self.half[:, 0] + s * self.half[:, 1], s * self.half[:, 0] + c * self.half[:, 1]])
        return np.column_stack([self.centre - ext, self.z0]), np.column_stack([self.centre + ext, self.z1])


@dataclass
class Ellipsoids:
    """Axis-aligned ellipsoids: ``centre [E, 3]``, ``radii [E, 3]``, ``role [E]``, ``colour [E, 3]``."""

    centre: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radii: np.ndarray = field(default_factory=lambda: np.ones((0, 3)))
    role: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    colour: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __len__(self) -> int:
        return len(self.centre)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        return self.centre - self.radii, self.centre + self.radii


@dataclass
class Capsules:
    """Segments ``a, b [C, 3]`` swept by a sphere of ``radius [C]``; ``role [C]``, ``colour [C, 3]``."""

    a: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    b: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    role: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    colour: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __len__(self) -> int:
        return len(self.radius)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        r = self.radius[:, None]
        return np.minimum(self.a, self.b) - r, np.maximum(self.a, self.b) + r


@dataclass
class Ponds:
    """Horizontal water ellipses: ``centre [P, 2]``, ``radii [P, 2]`` (x, y), water level ``z [P]``."""

    centre: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    radii: np.ndarray = field(default_factory=lambda: np.ones((0, 2)))
    z: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.z)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        return np.column_stack([self.centre - self.radii, self.z - 0.01]), np.column_stack([self.centre + self.radii, self.z + 0.01])


@dataclass
class PhotoScene:
    """Everything the ray caster intersects, and the layout the materials read textures from
    (``layout is None``: plain grey ground, for test scenes)."""

    terrain: Terrain
    boxes: Boxes
    ellipsoids: Ellipsoids
    capsules: Capsules
    ponds: Ponds
    layout: CityLayout | None = None
    building_base: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [len(layout.buildings)] facade v = 0

    def summary(self) -> dict:
        roles = {name: 0 for name in ("building", "roof_box", "car", "canopy", "marker", "trunk", "pole", "wire")}
        names = list(roles)
        for part in (self.boxes, self.ellipsoids, self.capsules):
            for r in part.role:
                roles[names[int(r)]] += 1
        return {"primitives": roles, "ponds": len(self.ponds), "terrain_z_range": list(self.terrain.z_range)}


def make_terrain(params: SyntheticUAVParams, bounds: tuple[float, float, float, float]) -> Terrain:
    """The presets' hills sampled on a grid around ``bounds`` (flat: no grid)."""
    if params.terrain_amplitude <= 0:
        return Terrain()
    x0, y0, x1, y1 = bounds
    x0, y0, x1, y1 = x0 - TERRAIN_PAD, y0 - TERRAIN_PAD, x1 + TERRAIN_PAD, y1 + TERRAIN_PAD
    xs = x0 + np.arange(int(math.ceil((x1 - x0) / TERRAIN_CELL)) + 2) * TERRAIN_CELL
    ys = y0 + np.arange(int(math.ceil((y1 - y0) / TERRAIN_CELL)) + 2) * TERRAIN_CELL
    xx, yy = np.meshgrid(xs, ys)
    heights = terrain_height(xx.ravel(), yy.ravel(), params).reshape(xx.shape)
    return Terrain(float(xs[0]), float(ys[0]), TERRAIN_CELL, heights)


def _building_boxes(layout: CityLayout, terrain: Terrain) -> tuple[list[tuple], np.ndarray]:
    rows, bases = [], []
    for k, b in enumerate(layout.buildings):
        xs, ys = np.array([b.x0, b.x1, b.x0, b.x1, (b.x0 + b.x1) / 2]), np.array([b.y0, b.y0, b.y1, b.y1, (b.y0 + b.y1) / 2])
        ground = terrain.height(xs, ys)
        base = float(ground[-1])
        bases.append(base)
        centre = ((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2)
        rows.append((centre, ((b.x1 - b.x0) / 2, (b.y1 - b.y0) / 2), 0.0, float(ground.min()) - 0.5, base + b.height, ROLE_BUILDING, k, b.wall_colour))
    return rows, np.array(bases)


def _roof_box_rows(layout: CityLayout, bases: np.ndarray) -> list[tuple]:
    """Roof equipment sits on its building's roof (the box knows no building: find it by position)."""
    rows = []
    for k, box in enumerate(layout.roof_boxes):
        cx, cy = (box.lo[:2] + box.hi[:2]) / 2
        lift = 0.0
        for j, b in enumerate(layout.buildings):
            if b.x0 <= cx <= b.x1 and b.y0 <= cy <= b.y1:
                lift = bases[j]
                break
        rows.append(((cx, cy), tuple((box.hi[:2] - box.lo[:2]) / 2), 0.0, box.lo[2] + lift - 0.05, box.hi[2] + lift, ROLE_ROOF_BOX, k, box.colour))
    return rows


def _car_rows(layout: CityLayout, terrain: Terrain) -> list[tuple]:
    rows = []
    for k, (x, y, yaw, *colour) in enumerate(layout.cars):
        z = float(terrain.height(np.array([x]), np.array([y]))[0])
        rows.append(((x, y), (CAR_LENGTH / 2, CAR_WIDTH / 2), yaw, z - 0.3, z + CAR_HEIGHT, ROLE_CAR, k, np.array(colour)))
    return rows


def _boxes_from_rows(rows: list[tuple]) -> Boxes:
    if not rows:
        return Boxes()
    cols = list(zip(*rows))
    return Boxes(
        centre=np.array(cols[0], dtype=np.float64).reshape(-1, 2), half=np.array(cols[1], dtype=np.float64).reshape(-1, 2),
        yaw=np.array(cols[2], dtype=np.float64), z0=np.array(cols[3], dtype=np.float64), z1=np.array(cols[4], dtype=np.float64),
        role=np.array(cols[5], dtype=np.int64), index=np.array(cols[6], dtype=np.int64), colour=np.array(cols[7], dtype=np.float64).reshape(-1, 3),
    )


def _trees(layout: CityLayout, terrain: Terrain) -> tuple[Ellipsoids, list[tuple]]:
    """Canopies (radii r, r, 0.8 r above a trunk, as the Gaussian trees) and trunk capsules."""
    if len(layout.trees) == 0:
        return Ellipsoids(), []
    x, y, trunk, radius = layout.trees[:, 0], layout.trees[:, 1], layout.trees[:, 2], layout.trees[:, 3]
    ground = terrain.height(x, y)
    radii = np.column_stack([radius, radius, 0.8 * radius])
    centre = np.column_stack([x, y, ground + trunk + radii[:, 2]])
    canopies = Ellipsoids(centre, radii, np.full(len(x), ROLE_CANOPY), layout.trees[:, 4:7].copy())
    trunks = [((xi, yi, g - 0.3), (xi, yi, g + t + 0.5 * r), 0.16, ROLE_TRUNK, np.array([0.3, 0.22, 0.14])) for xi, yi, g, t, r in zip(x, y, ground, trunk, radius)]
    return canopies, trunks


def _ponds(layout: CityLayout, terrain: Terrain, photo: PhotoWorldParams, rng: np.random.Generator) -> Ponds:
    """A pond in some park blocks, where the block has most room between its trees and edges."""
    centres, radii, levels = [], [], []
    x0, y0, x1, y1 = layout.bounds
    trees = layout.trees
    for i in range(len(layout.block_lo_x)):
        for j in range(len(layout.block_lo_y)):
            if layout.block_kinds[i, j] != tex.BLOCK_PARK or rng.uniform() >= photo.pond_probability:
                continue
            bx0, bx1 = max(layout.block_lo_x[i], x0) + 4.0, min(layout.block_hi_x[i], x1) - 4.0
            by0, by1 = max(layout.block_lo_y[j], y0) + 4.0, min(layout.block_hi_y[j], y1) - 4.0
            ratio, flip = rng.uniform(0.55, 1.0), rng.uniform() < 0.5
            if bx1 - bx0 < 12 or by1 - by0 < 12:
                continue
            gx, gy = np.meshgrid(np.linspace(bx0, bx1, 15), np.linspace(by0, by1, 15))
            gx, gy = gx.ravel(), gy.ravel()
            room = np.minimum.reduce([gx - bx0, bx1 - gx, gy - by0, by1 - gy])
            if len(trees):
                crowns = np.hypot(gx[:, None] - trees[None, :, 0], gy[:, None] - trees[None, :, 1]) - trees[None, :, 3] - 1.0
                room = np.minimum(room, crowns.min(1))
            best = int(np.argmax(room))
            r = min(float(room[best]), 30.0)
            if r < 5.0:
                continue
            centres.append((gx[best], gy[best]))
            radii.append((r, r * ratio) if flip else (r * ratio, r))
            levels.append(float(terrain.height(gx[best : best + 1], gy[best : best + 1])[0]) + 0.03)
    if not centres:
        return Ponds()
    return Ponds(np.array(centres), np.array(radii), np.array(levels))


def _poles_and_wires(layout: CityLayout, terrain: Terrain, photo: PhotoWorldParams, rng: np.random.Generator) -> list[tuple]:
    """Utility poles on one sidewalk of each north-south road, two sagging wires between neighbours."""
    if photo.pole_spacing <= 0:
        return []
    x0, y0, x1, y1 = layout.bounds
    half = layout.road_width / 2
    rows = []
    for line in layout.road_x:
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        px = line + side * (half + 0.6 * layout.sidewalk_width)
        ys = np.arange(y0 + rng.uniform(2.0, photo.pole_spacing), y1 - 2.0, photo.pole_spacing)
        ys = np.array([y for y in ys if len(layout.road_y) == 0 or np.min(np.abs(layout.road_y - y)) > half + layout.sidewalk_width + 1.0])
        if len(ys) == 0 or not (x0 < px < x1):
            continue
        ground = terrain.height(np.full(len(ys), px), ys)
        tops = [np.array([px, y, g + photo.pole_height]) for y, g in zip(ys, ground)]
        for y, g in zip(ys, ground):
            rows.append(((px, y, g - 0.2), (px, y, g + photo.pole_height + 0.3), 0.13, ROLE_POLE, np.array([0.46, 0.45, 0.43])))
        for a, b in zip(tops[:-1], tops[1:]):
            if b[1] - a[1] > 1.5 * photo.pole_spacing:
                continue  # a skipped crossing: no wire across the road
            for offset in (-0.45, 0.45):
                rows += _sagging_wire(a + [offset, 0, -0.2], b + [offset, 0, -0.2], sag=0.35, radius=photo.wire_radius)
    return rows


def _sagging_wire(a: np.ndarray, b: np.ndarray, sag: float, radius: float, pieces: int = 4) -> list[tuple]:
    s = np.linspace(0.0, 1.0, pieces + 1)
    points = a[None, :] + s[:, None] * (b - a)[None, :]
    points[:, 2] -= 4.0 * sag * s * (1.0 - s)  # a parabola through both ends
    return [(tuple(p), tuple(q), radius, ROLE_WIRE, np.array([0.08, 0.08, 0.08])) for p, q in zip(points[:-1], points[1:])]


def _capsules_from_rows(rows: list[tuple]) -> Capsules:
    if not rows:
        return Capsules()
    cols = list(zip(*rows))
    return Capsules(
        np.array(cols[0], dtype=np.float64), np.array(cols[1], dtype=np.float64), np.array(cols[2], dtype=np.float64),
        np.array(cols[3], dtype=np.int64), np.array(cols[4], dtype=np.float64).reshape(-1, 3),
    )


def carve_ponds(terrain: Terrain, ponds: Ponds, depth: float = 0.6, bank: float = 0.15, ring: float = 0.4) -> None:
    """Dig each pond's basin into the hills (in place): the ground under the water sits ``depth``
    below it, and a bank ``bank`` above the water rises or falls back to the hillside over
    ``ring`` pond radii, so no hillside covers the water and no water floats over a slope."""
    if terrain.heights is None or len(ponds) == 0:
        return
    ny, nx = terrain.heights.shape
    xs = terrain.x0 + np.arange(nx) * terrain.cell
    ys = terrain.y0 + np.arange(ny) * terrain.cell
    for (cx, cy), (rx, ry), level in zip(ponds.centre, ponds.radii, ponds.z):
        ix = slice(max(0, int((cx - (1 + ring) * rx - terrain.x0) / terrain.cell) - 1), min(nx, int((cx + (1 + ring) * rx - terrain.x0) / terrain.cell) + 2))
        iy = slice(max(0, int((cy - (1 + ring) * ry - terrain.y0) / terrain.cell) - 1), min(ny, int((cy + (1 + ring) * ry - terrain.y0) / terrain.cell) + 2))
        gx, gy = np.meshgrid(xs[ix], ys[iy])
        rho = np.sqrt(((gx - cx) / rx) ** 2 + ((gy - cy) / ry) ** 2)
        original = terrain.heights[iy, ix]
        w = np.clip((rho - 1.0) / ring, 0.0, 1.0)
        w = w * w * (3 - 2 * w)  # smooth bank
        shore = (level + bank) * (1 - w) + original * w
        terrain.heights[iy, ix] = np.where(rho < 1.0, level - depth, shore)


def build_photo_scene(layout: CityLayout, params: SyntheticUAVParams, photo: PhotoWorldParams, rng_extras: np.random.Generator) -> PhotoScene:
    """The analytic scene of ``layout`` (see module doc); ``rng_extras`` places ponds and poles."""
    terrain = make_terrain(params, layout.bounds)
    ponds = _ponds(layout, terrain, photo, rng_extras)
    carve_ponds(terrain, ponds)  # before anything is set on the ground
    building_rows, bases = _building_boxes(layout, terrain)
    boxes = _boxes_from_rows(building_rows + _roof_box_rows(layout, bases) + _car_rows(layout, terrain))
    canopies, trunks = _trees(layout, terrain)
    capsules = _capsules_from_rows(trunks + _poles_and_wires(layout, terrain, photo, rng_extras))
    return PhotoScene(terrain, boxes, canopies, capsules, ponds, layout, bases)
