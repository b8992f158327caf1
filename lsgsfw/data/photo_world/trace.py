"""Closest hits and occlusion: which rays need testing against which primitive, then the exact tests.

Testing every ray against every primitive would cost rays x primitives. Three ways to find the
few pairs that can hit, one per kind of ray:

* camera rays (:class:`RayGrid`): a primitive can only be hit by the rays inside its bounding
  box's projection, a rectangle of the image; the pairs are that rectangle's rays;
* shadow rays (one direction, the sun's): projected along the sun onto z = 0, a ray is a point,
  and it can only meet a primitive whose projected bounding box holds that point;
* other rays (reflections, few): a slab test against every bounding box of a small set.

The terrain is tested against every ray (one vectorised solve).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import intersect
from .scene import PhotoScene

KIND_SKY, KIND_TERRAIN, KIND_BOX, KIND_ELLIPSOID, KIND_CAPSULE, KIND_POND = -1, 0, 1, 2, 3, 4
PRIMITIVE_KINDS = (KIND_BOX, KIND_ELLIPSOID, KIND_CAPSULE, KIND_POND)
NEAR = 0.05  # metres: bounding boxes closer to the camera than this use the whole image


@dataclass
class Hits:
    """First hit of each ray: ``t [n]`` (inf: sky), ``kind [n]`` KIND_*, ``prim [n]`` index in its kind."""

    t: np.ndarray
    kind: np.ndarray
    prim: np.ndarray

    def points(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """``[n, 3]`` hit points (meaningless where ``kind == KIND_SKY``)."""
        t = np.where(np.isfinite(self.t), self.t, 0.0)
        return o + t[:, None] * d


@dataclass
class RayGrid:
    """A regular grid of image sample positions: ``u = u0 + c * du`` for ``c < nu``, ``v`` alike;
    ray index ``r * nu + c``. Supersampling ``s``: ``u0 = 0.5 / s``, ``du = 1 / s`` (pixel centres
    at +0.5 for ``s = 1``)."""

    u0: float
    v0: float
    du: float
    dv: float
    nu: int
    nv: int

    @classmethod
    def supersampled(cls, width: int, height: int, s: int) -> "RayGrid":
        return cls(0.5 / s, 0.5 / s, 1.0 / s, 1.0 / s, width * s, height * s)

    def uv(self) -> tuple[np.ndarray, np.ndarray]:
        """``[nv * nu]`` sample positions in pixels."""
        vv, uu = np.meshgrid(self.v0 + np.arange(self.nv) * self.dv, self.u0 + np.arange(self.nu) * self.du, indexing="ij")
        return uu.ravel(), vv.ravel()

    def columns(self, u_lo: float, u_hi: float) -> tuple[int, int]:
        return max(0, int(math.ceil((u_lo - self.u0) / self.du))), min(self.nu, int(math.floor((u_hi - self.u0) / self.du)) + 1)

    def rows(self, v_lo: float, v_hi: float) -> tuple[int, int]:
        return max(0, int(math.ceil((v_lo - self.v0) / self.dv))), min(self.nv, int(math.floor((v_hi - self.v0) / self.dv)) + 1)


def primitive_bounds(scene: PhotoScene) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """World bounding boxes ``lo, hi [P, 3]`` of every primitive kind."""
    return {KIND_BOX: scene.boxes.aabb(), KIND_ELLIPSOID: scene.ellipsoids.aabb(), KIND_CAPSULE: scene.capsules.aabb(), KIND_POND: scene.ponds.aabb()}


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``[P, 8, 3]`` corners of boxes ``lo, hi [P, 3]``."""
    bits = np.array([[(k >> i) & 1 for i in range(3)] for k in range(8)], dtype=bool)  # [8, 3]
    return np.where(bits[None], hi[:, None, :], lo[:, None, :])


def camera_pairs(bounds: dict[int, tuple[np.ndarray, np.ndarray]], K: np.ndarray, cam_from_world: np.ndarray, grid: RayGrid, margin_px: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """(ray index, primitive index) ``[m]`` pairs per kind: the grid's rays inside each primitive's
    projected bounding box, grown by ``margin_px`` (the motion blur moves rays by less)."""
    index = np.arange(grid.nu * grid.nv).reshape(grid.nv, grid.nu)
    pairs = {}
    R, t = cam_from_world[:3, :3], cam_from_world[:3, 3]
    for kind, (lo, hi) in bounds.items():
        if len(lo) == 0:
            continue
        cam = _corners(lo, hi) @ R.T + t  # [P, 8, 3]
        z = cam[..., 2]
        in_front = z.min(1) > NEAR
        behind = z.max(1) <= NEAR  # wholly behind the camera: no ray meets it
        zs = np.maximum(z, NEAR)
        u = K[0, 0] * cam[..., 0] / zs + K[0, 2]
        v = K[1, 1] * cam[..., 1] / zs + K[1, 2]
        u_lo, u_hi = np.where(in_front, u.min(1) - margin_px, -np.inf), np.where(in_front, u.max(1) + margin_px, np.inf)
        v_lo, v_hi = np.where(in_front, v.min(1) - margin_px, -np.inf), np.where(in_front, v.max(1) + margin_px, np.inf)
        rays, prims = [], []
        for p in np.flatnonzero(~behind):
            c0, c1 = grid.columns(u_lo[p], u_hi[p])
            r0, r1 = grid.rows(v_lo[p], v_hi[p])
            if c1 > c0 and r1 > r0:
                block = index[r0:r1, c0:c1].ravel()
                rays.append(block)
                prims.append(np.full(len(block), p))
        if rays:
            pairs[kind] = (np.concatenate(rays), np.concatenate(prims))
    return pairs


def box_pairs(o: np.ndarray, d: np.ndarray, bounds: dict[int, tuple[np.ndarray, np.ndarray]], t_min: float, chunk: int = 4096) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """All (ray, primitive) pairs whose bounding box the ray crosses beyond ``t_min`` (brute force:
    for few rays or few primitives)."""
    pairs = {}
    for kind, (lo, hi) in bounds.items():
        if len(lo) == 0 or len(o) == 0:
            continue
        rays, prims = [], []
        inv = intersect._safe_inverse(d)
        for start in range(0, len(o), chunk):
            oc, ic = o[start : start + chunk, None, :], inv[start : start + chunk, None, :]
            t1, t2 = (lo[None] - oc) * ic, (hi[None] - oc) * ic
            near, far = np.minimum(t1, t2).max(2), np.maximum(t1, t2).min(2)
            r, p = np.nonzero((far >= near) & (far > t_min))
            rays.append(r + start)
            prims.append(p)
        pairs[kind] = (np.concatenate(rays), np.concatenate(prims))
    return pairs


def sun_pairs(points: np.ndarray, sun: np.ndarray, bounds: dict[int, tuple[np.ndarray, np.ndarray]]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """(point, primitive) pairs whose shadow ray ``points + t sun`` may meet the primitive: the
    point's projection along the sun falls in the primitive's projected bounding box, and the
    point lies below the box's top."""
    slope = sun[:2] / max(sun[2], 1e-6)
    q = points[:, :2] - points[:, 2:3] * slope  # [n, 2] where the shadow ray meets z = 0
    order = np.argsort(q[:, 0], kind="stable")
    qx = q[order, 0]
    pairs = {}
    for kind, (lo, hi) in bounds.items():
        if len(lo) == 0:
            continue
        corners = _corners(lo, hi)  # [P, 8, 3]
        proj = corners[..., :2] - corners[..., 2:3] * slope  # [P, 8, 2]
        plo, phi = proj.min(1), proj.max(1)
        starts = np.searchsorted(qx, plo[:, 0], side="left")
        ends = np.searchsorted(qx, phi[:, 0], side="right")
        rays, prims = [], []
        for p in np.flatnonzero(ends > starts):
            idx = order[starts[p] : ends[p]]
            idx = idx[(q[idx, 1] >= plo[p, 1]) & (q[idx, 1] <= phi[p, 1]) & (points[idx, 2] < hi[p, 2])]
            if len(idx):
                rays.append(idx)
                prims.append(np.full(len(idx), p))
        if rays:
            pairs[kind] = (np.concatenate(rays), np.concatenate(prims))
    return pairs


def pair_distances(scene: PhotoScene, kind: int, o: np.ndarray, d: np.ndarray, prim: np.ndarray, t_min: float) -> np.ndarray:
    """Exact ``t [m]`` of pairs of one kind (rays ``o, d [m, 3]`` already gathered)."""
    if kind == KIND_BOX:
        b = scene.boxes
        return intersect.ray_boxes(o, d, b.centre[prim], b.half[prim], b.yaw[prim], b.z0[prim], b.z1[prim], t_min)
    if kind == KIND_ELLIPSOID:
        e = scene.ellipsoids
        return intersect.ray_ellipsoids(o, d, e.centre[prim], e.radii[prim], t_min)
    if kind == KIND_CAPSULE:
        c = scene.capsules
        return intersect.ray_capsules(o, d, c.a[prim], c.b[prim], c.radius[prim], t_min)
    if kind == KIND_POND:
        p = scene.ponds
        return intersect.ray_horizontal_ellipses(o, d, p.centre[prim], p.radii[prim], p.z[prim], t_min)
    raise ValueError(f"unknown primitive kind {kind}")


def closest_hits(scene: PhotoScene, o: np.ndarray, d: np.ndarray, pairs: dict[int, tuple[np.ndarray, np.ndarray]], t_min: float = 0.0, terrain: bool = True) -> Hits:
    """First hit of rays ``o, d [n, 3]`` among the candidate ``pairs`` (and the terrain)."""
    n = len(o)
    best = intersect.ray_terrain(o, d, scene.terrain, t_min) if terrain else np.full(n, np.inf)
    kind = np.where(np.isfinite(best), KIND_TERRAIN, KIND_SKY).astype(np.int8)
    prim = np.zeros(n, dtype=np.int64)
    for k, (rays, prims) in pairs.items():
        if len(rays) == 0:
            continue
        t = pair_distances(scene, k, o[rays], d[rays], prims, t_min)
        hit = np.isfinite(t)
        rays, prims, t = rays[hit], prims[hit], t[hit]
        if len(rays) == 0:
            continue
        nearest = np.full(n, np.inf)
        np.minimum.at(nearest, rays, t)  # this kind's closest per ray
        win = t == nearest[rays]
        rays, prims, t = rays[win], prims[win], t[win]
        closer = t < best[rays]
        rays, prims, t = rays[closer], prims[closer], t[closer]
        best[rays] = t
        kind[rays] = k
        prim[rays] = prims
    return Hits(best, kind, prim)


def occluded(scene: PhotoScene, points: np.ndarray, direction: np.ndarray, t_min: float = 0.02) -> np.ndarray:
    """Boolean ``[n]``: the ray ``points [n, 3] + t direction [3]`` (``t > t_min``) meets a primitive
    (terrain left out: the hills are too gentle to shade themselves; water casts no shadow)."""
    bounds = primitive_bounds(scene)
    bounds.pop(KIND_POND)
    blocked = np.zeros(len(points), dtype=bool)
    dirs = np.broadcast_to(direction, points.shape)
    for kind, (rays, prims) in sun_pairs(points, direction, bounds).items():
        keep = ~blocked[rays]  # already shaded by an earlier kind: no need to test again
        rays, prims = rays[keep], prims[keep]
        if len(rays):
            t = pair_distances(scene, kind, points[rays], dirs[rays], prims, t_min)
            blocked[rays[np.isfinite(t)]] = True
    return blocked
