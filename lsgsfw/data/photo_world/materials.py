"""What the surface is at each hit: normal, albedo, reflectance and a semantic class.

Albedos are the Gaussian world's procedural textures (:mod:`lsgsfw.data.synthetic_uav.textures`:
roads, sidewalks, parks, parking, facades, roofs), evaluated at the exact hit point instead of at a
splat centre. Glass (facade windows, curtain walls, shop fronts, car windows) and water are
reflective: their Fresnel reflectance at normal incidence ``f0`` is > 0 and the shader mixes in
what the mirror direction sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..synthetic_uav import textures as tex
from ..synthetic_uav.city import CAR_LENGTH
from ..synthetic_uav.noise import fbm, hash_ints, value_noise
from . import scene as sc
from .trace import KIND_BOX, KIND_CAPSULE, KIND_ELLIPSOID, KIND_POND, KIND_SKY, KIND_TERRAIN, Hits

SEMANTIC_NAMES = ("sky", "ground", "water", "wall", "glass", "roof", "roof_box", "car", "tree", "pole", "wire", "marker")
SKY, GROUND, WATER, WALL, GLASS, ROOF, ROOF_BOX, CAR, TREE, POLE, WIRE, MARKER = range(len(SEMANTIC_NAMES))
GLASS_F0, WATER_F0 = 0.08, 0.02  # coated facade glass reflects more than water at normal incidence
WATER_ALBEDO = np.array([0.05, 0.085, 0.09])
SHALLOW_ALBEDO, ALGAE_ALBEDO = np.array([0.2, 0.22, 0.14]), np.array([0.16, 0.24, 0.1])
GROUND_GREY = np.array([0.45, 0.45, 0.45])  # ground of test scenes without a layout

# Box faces by outward local normal: 0 +x, 1 -x, 2 +y, 3 -y, 4 top, 5 bottom.
FACE_NORMALS = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]])
# Which wall of the Gaussian world's counter-clockwise corners a side face is: -y 0, +x 1, +y 2, -x 3.
WALL_OF_FACE = {3: 0, 0: 1, 2: 2, 1: 3}


@dataclass
class Surface:
    """Per hit: ``normal [n, 3]`` (unit, facing the ray), ``albedo [n, 3]``, ``f0 [n]``
    (0: matte), ``emissive [n]`` (markers: the albedo is the radiance), ``leafy [n]`` (soft
    terminator), ``semantic [n]`` (uint8 index of :data:`SEMANTIC_NAMES`)."""

    normal: np.ndarray
    albedo: np.ndarray
    f0: np.ndarray
    emissive: np.ndarray
    leafy: np.ndarray
    semantic: np.ndarray


def _box_local(points: np.ndarray, boxes: sc.Boxes, prim: np.ndarray) -> np.ndarray:
    """``[n, 3]`` hit points in their box's frame (x, y rotated by -yaw about the centre; z world)."""
    c, s = np.cos(boxes.yaw[prim]), np.sin(boxes.yaw[prim])
    dx, dy = points[:, 0] - boxes.centre[prim, 0], points[:, 1] - boxes.centre[prim, 1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, points[:, 2]])


def box_faces(points: np.ndarray, boxes: sc.Boxes, prim: np.ndarray) -> np.ndarray:
    """``[n]`` face (0 +x, 1 -x, 2 +y, 3 -y, 4 top, 5 bottom) of boxes ``prim`` nearest to the hit points."""
    local = _box_local(points, boxes, prim)
    hx, hy = boxes.half[prim, 0], boxes.half[prim, 1]
    gaps = np.column_stack([np.abs(local[:, 0] - hx), np.abs(local[:, 0] + hx), np.abs(local[:, 1] - hy), np.abs(local[:, 1] + hy), np.abs(local[:, 2] - boxes.z1[prim]), np.abs(local[:, 2] - boxes.z0[prim])])
    return gaps.argmin(1)


def _normals(scene: sc.PhotoScene, hits: Hits, points: np.ndarray, d: np.ndarray) -> np.ndarray:
    normal = np.zeros_like(points)
    normal[:, 2] = 1.0
    sel = hits.kind == KIND_TERRAIN
    if sel.any():
        gx, gy = scene.terrain.gradient(points[sel, 0], points[sel, 1])
        normal[sel] = np.column_stack([-gx, -gy, np.ones(len(gx))])
    sel = hits.kind == KIND_BOX
    if sel.any():
        prim = hits.prim[sel]
        local_n = FACE_NORMALS[box_faces(points[sel], scene.boxes, prim)]
        c, s = np.cos(scene.boxes.yaw[prim]), np.sin(scene.boxes.yaw[prim])
        normal[sel] = np.column_stack([c * local_n[:, 0] - s * local_n[:, 1], s * local_n[:, 0] + c * local_n[:, 1], local_n[:, 2]])
    sel = hits.kind == KIND_ELLIPSOID
    if sel.any():
        e, prim = scene.ellipsoids, hits.prim[sel]
        normal[sel] = (points[sel] - e.centre[prim]) / e.radii[prim] ** 2
    sel = hits.kind == KIND_CAPSULE
    if sel.any():
        c, prim = scene.capsules, hits.prim[sel]
        axis = c.b[prim] - c.a[prim]
        s = np.clip(((points[sel] - c.a[prim]) * axis).sum(1) / np.maximum((axis * axis).sum(1), 1e-12), 0.0, 1.0)
        normal[sel] = points[sel] - (c.a[prim] + s[:, None] * axis)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    facing = (normal * d).sum(1) > 0  # seen from behind (inside a pond's disc from below, ...)
    normal[facing] *= -1.0
    return normal


def _building_materials(scene: sc.PhotoScene, points: np.ndarray, prim: np.ndarray, out: Surface, rows: np.ndarray) -> None:
    """Walls (facade texture, glass) and roofs of the building boxes ``prim`` at ``rows`` of ``out``."""
    faces = box_faces(points, scene.boxes, prim)
    index = scene.boxes.index[prim]
    for k in np.unique(index):
        b = scene.layout.buildings[k]
        base = scene.building_base[k]
        of_building = index == k
        for face in np.unique(faces[of_building]):
            sel = of_building & (faces == face)
            x, y, z = points[sel, 0], points[sel, 1], points[sel, 2]
            where = rows[sel]
            if face >= 4:
                out.albedo[where] = tex.roof_albedo(x, y, b)
                out.semantic[where] = ROOF
                continue
            wall = WALL_OF_FACE[int(face)]
            u = (x - b.x0, y - b.y0, b.x1 - x, b.y1 - y)[wall]
            v = z - base
            out.albedo[where] = tex.facade_albedo(u, v, b, wall)
            glass = tex.facade_glass_mask(u, v, b)
            out.f0[where[glass]] = GLASS_F0
            out.semantic[where] = np.where(glass, GLASS, WALL)


def _roof_box_materials(scene: sc.PhotoScene, points: np.ndarray, prim: np.ndarray, out: Surface, rows: np.ndarray) -> None:
    """Metal boxes: a tone per 0.3 m panel, louvres on the sides."""
    faces = box_faces(points, scene.boxes, prim)
    local = _box_local(points, scene.boxes, prim)
    u = np.where(faces >= 4, local[:, 0], np.where(faces < 2, local[:, 1], local[:, 0]))
    tone = 1.0 + 0.15 * (hash_ints(np.floor(u / 0.3).astype(np.int64), scene.boxes.index[prim], seed=71) - 0.5)
    tone *= np.where((faces < 4) & (np.mod(u, 0.5) < 0.12), 0.75, 1.0)
    out.albedo[rows] = scene.boxes.colour[prim] * tone[:, None]
    out.semantic[rows] = ROOF_BOX


def _car_materials(scene: sc.PhotoScene, points: np.ndarray, prim: np.ndarray, out: Surface, rows: np.ndarray) -> None:
    """Body colour, glass (windscreens on top, a band around the sides), dark tyres."""
    faces = box_faces(points, scene.boxes, prim)
    local = _box_local(points, scene.boxes, prim)
    height = local[:, 2] - (scene.boxes.z0[prim] + 0.3)  # above the car's ground
    along = local[:, 0] / CAR_LENGTH + 0.5  # 0 rear .. 1 front
    top = faces == 4
    glass = np.where(top, ((along > 0.55) & (along < 0.75)) | ((along > 0.12) & (along < 0.25)), (height > 0.95) & (height < 1.35))
    tyre = ~top & (height < 0.55)
    albedo = scene.boxes.colour[prim].copy()
    albedo[glass] = np.array([0.08, 0.1, 0.13])
    albedo[tyre] = np.array([0.05, 0.05, 0.05])
    out.albedo[rows] = albedo
    out.f0[rows[glass]] = GLASS_F0
    out.semantic[rows] = np.where(glass, GLASS, CAR)


def _canopy_albedo(points: np.ndarray, colour: np.ndarray, prim: np.ndarray) -> np.ndarray:
    """Leaves: sunlit and shaded clumps (noise in world position, so every view agrees)."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    clumps = 1.0 + 0.6 * fbm(x + 0.7 * z, y - 0.5 * z, 0.9, 2, 81)
    leaves = 0.55 + 0.8 * value_noise(x * 1.3 + 0.4 * z + 17.0 * prim, y * 1.3 - 0.3 * z, 3.0, 82)
    return colour * (clumps * leaves)[:, None]


def _water_albedo(ponds: sc.Ponds, points: np.ndarray, prim: np.ndarray) -> np.ndarray:
    """What shows through the water: dark depths, shallows and weed near the shore, drifting algae."""
    rel = (points[:, :2] - ponds.centre[prim]) / ponds.radii[prim]
    shallow = np.clip((np.sqrt((rel * rel).sum(1)) - 0.65) / 0.35, 0.0, 1.0) ** 2
    algae = np.clip(fbm(points[:, 0], points[:, 1], 0.15, 3, 93) * 3.0, 0.0, 1.0)
    colour = WATER_ALBEDO[None] * (1.0 - shallow[:, None]) + SHALLOW_ALBEDO[None] * shallow[:, None]
    return colour * (1.0 - 0.4 * algae[:, None]) + ALGAE_ALBEDO[None] * 0.4 * algae[:, None]


def surfaces(scene: sc.PhotoScene, hits: Hits, points: np.ndarray, d: np.ndarray) -> Surface:
    """The :class:`Surface` at ``points [n, 3]`` hit by rays of direction ``d [n, 3]``."""
    n = len(points)
    out = Surface(_normals(scene, hits, points, d), np.zeros((n, 3)), np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), np.full(n, SKY, dtype=np.uint8))
    rows = np.flatnonzero(hits.kind == KIND_TERRAIN)
    if len(rows):
        out.albedo[rows] = GROUND_GREY if scene.layout is None else tex.ground_albedo(points[rows, 0], points[rows, 1], scene.layout)
        out.semantic[rows] = GROUND
    rows = np.flatnonzero(hits.kind == KIND_POND)
    out.albedo[rows] = _water_albedo(scene.ponds, points[rows], hits.prim[rows])
    out.f0[rows] = WATER_F0
    out.semantic[rows] = WATER
    rows = np.flatnonzero(hits.kind == KIND_BOX)
    roles = scene.boxes.role[hits.prim[rows]]
    for role, material in ((sc.ROLE_BUILDING, _building_materials), (sc.ROLE_ROOF_BOX, _roof_box_materials), (sc.ROLE_CAR, _car_materials)):
        sel = rows[roles == role]
        if len(sel):
            material(scene, points[sel], hits.prim[sel], out, sel)
    rows = np.flatnonzero(hits.kind == KIND_ELLIPSOID)
    if len(rows):
        prim = hits.prim[rows]
        marker = scene.ellipsoids.role[prim] == sc.ROLE_MARKER
        colour = scene.ellipsoids.colour[prim]
        out.albedo[rows] = np.where(marker[:, None], colour, _canopy_albedo(points[rows], colour, prim))
        out.emissive[rows] = marker
        out.leafy[rows] = ~marker
        out.semantic[rows] = np.where(marker, MARKER, TREE)
    rows = np.flatnonzero(hits.kind == KIND_CAPSULE)
    if len(rows):
        prim = hits.prim[rows]
        out.albedo[rows] = scene.capsules.colour[prim]
        role = scene.capsules.role[prim]
        out.semantic[rows] = np.select([role == sc.ROLE_TRUNK, role == sc.ROLE_POLE], [TREE, POLE], WIRE)
    out.semantic[hits.kind == KIND_SKY] = SKY
    return out
