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
from .scene import ROLE_WIRE, PhotoScene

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
        """Column range ``[c0, c1)`` of the samples with ``u_lo <= u <= u_hi`` (infinite bounds allowed)."""
        return _index_range(u_lo, u_hi, self.u0, self.du, self.nu)

    def rows(self, v_lo: float, v_hi: float) -> tuple[int, int]:
        return _index_range(v_lo, v_hi, self.v0, self.dv, self.nv)


def _index_range(lo: float, hi: float, start: float, step: float, count: int) -> tuple[int, int]:
    first = (min(max(lo, -1e9), 1e9) - start) / step
    last = (min(max(hi, -1e9), 1e9) - start) / step
    return max(0, int(math.ceil(first))), min(count, int(math.floor(last)) + 1)


def primitive_bounds(scene: PhotoScene) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """World bounding boxes ``lo, hi [P, 3]`` of every primitive kind."""
    return {KIND_BOX: scene.boxes.aabb(), KIND_ELLIPSOID: scene.ellipsoids.aabb(), KIND_CAPSULE: scene.capsules.aabb(), KIND_POND: scene.ponds.aabb()}


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``[P, 8, 3]`` corners of boxes ``lo, hi [P, 3]``."""
    bits = np.array([[(k >> i) & 1 for i in range(3)] for k in range(8)], dtype=bool)  # [8, 3]
    return np.where(bits[None], hi[:, None, :], lo[:, None, :])


_EDGES = np.array([(a, a | (1 << i)) for a in range(8) for i in range(3) if not a & (1 << i)])  # [12, 2] corner pairs


def _projected_bounds(cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pixel bounds (u_lo, u_hi, v_lo, v_hi ``[P]``) of boxes given by their corners in camera
    coordinates ``cam [P, 8, 3]``, and ``behind [P]`` (wholly behind the camera). A box that
    crosses the near plane is clipped there first: its in-front part is bounded by the corners in
    front and the points where its edges cross the plane."""
    z = cam[..., 2]
    a, b = cam[:, _EDGES[:, 0]], cam[:, _EDGES[:, 1]]  # [P, 12, 3]
    za, zb = a[..., 2], b[..., 2]
    crosses = (za - NEAR) * (zb - NEAR) < 0
    s = np.where(crosses, (NEAR - za) / np.where(crosses, zb - za, 1.0), 0.0)
    cuts = a + s[..., None] * (b - a)  # on the near plane where the edge crosses it
    points = np.concatenate([cam, cuts], axis=1)  # [P, 20, 3]
    valid = np.concatenate([z >= NEAR, crosses], axis=1)
    zs = np.maximum(points[..., 2], NEAR)
    u = K[0, 0] * points[..., 0] / zs + K[0, 2]
    v = K[1, 1] * points[..., 1] / zs + K[1, 2]
    u_lo, u_hi = np.where(valid, u, np.inf).min(1), np.where(valid, u, -np.inf).max(1)
    v_lo, v_hi = np.where(valid, v, np.inf).min(1), np.where(valid, v, -np.inf).max(1)
    return u_lo, u_hi, v_lo, v_hi, ~valid.any(1)


def camera_pairs(bounds: dict[int, tuple[np.ndarray, np.ndarray]], K: np.ndarray, cam_from_world: np.ndarray, grid: RayGrid, margin_px: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """(ray index, primitive index) ``[m]`` pairs per kind: the grid's rays inside each primitive's
    projected bounding box, grown by ``margin_px`` (the motion blur moves rays by less)."""
    index = np.arange(grid.nu * grid.nv).reshape(grid.nv, grid.nu)
    pairs = {}
    R, t = cam_from_world[:3, :3], cam_from_world[:3, 3]
    for kind, (lo, hi) in bounds.items():
        if len(lo) == 0:
            continue
        u_lo, u_hi, v_lo, v_hi, behind = _projected_bounds(_corners(lo, hi) @ R.T + t, K)
        u_lo, u_hi, v_lo, v_hi = u_lo - margin_px, u_hi + margin_px, v_lo - margin_px, v_hi + margin_px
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


def grid_pairs(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray, cell: float = 8.0, max_distance: float = 150.0) -> tuple[np.ndarray, np.ndarray]:
    """(ray, primitive) pairs of rays ``o, d [n, 3]`` and boxes ``lo, hi [P, 3]`` for rays in any
    direction: primitives are registered in the ``cell``-metre squares their footprint (grown by
    half a square) covers; each ray is sampled every half square along its horizontal path while
    it is within the primitives' height range (and ``max_distance`` m), and meets the primitives
    of the squares it visits. Sampling every half square with footprints grown by half a square
    finds every box the ray's path crosses."""
    if len(lo) == 0 or len(o) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    grow = 0.5 * cell
    origin = lo[:, :2].min(0) - grow
    c_lo = np.floor((lo[:, :2] - grow - origin) / cell).astype(np.int64)
    c_hi = np.floor((hi[:, :2] + grow - origin) / cell).astype(np.int64)
    nx, ny = int(c_hi[:, 0].max()) + 1, int(c_hi[:, 1].max()) + 1
    cells, owners = [], []  # CSR of primitives per square
    for p in range(len(lo)):
        ix, iy = np.meshgrid(np.arange(c_lo[p, 0], c_hi[p, 0] + 1), np.arange(c_lo[p, 1], c_hi[p, 1] + 1), indexing="ij")
        cells.append((ix * ny + iy).ravel())
        owners.append(np.full(ix.size, p))
    cells, owners = np.concatenate(cells), np.concatenate(owners)
    by_cell = np.argsort(cells, kind="stable")
    cells, owners = cells[by_cell], owners[by_cell]
    starts = np.searchsorted(cells, np.arange(nx * ny + 1))
    # the stretch of each ray inside the primitives' height range, as horizontal distances
    z_lo, z_hi = lo[:, 2].min(), hi[:, 2].max()
    inv_dz = intersect._safe_inverse(d[:, 2])
    t_a, t_b = (z_lo - o[:, 2]) * inv_dz, (z_hi - o[:, 2]) * inv_dz
    horizontal = np.linalg.norm(d[:, :2], axis=1)
    s0 = np.maximum(np.minimum(t_a, t_b), 0.0) * horizontal
    s1 = np.minimum(np.maximum(t_a, t_b) * horizontal, max_distance)
    steps = np.arange(int(np.ceil(max_distance / grow)) + 1) * grow  # [S]
    unit = d[:, :2] / np.maximum(horizontal, 1e-12)[:, None]
    samples = np.minimum(s0[:, None] + steps[None, :], s1[:, None])  # [n, S]; the last sample repeats the end
    xy = o[:, None, :2] + samples[..., None] * unit[:, None, :]
    ij = np.floor((xy - origin) / cell).astype(np.int64)
    inside = (s1 >= s0)[:, None] & (ij[..., 0] >= 0) & (ij[..., 0] < nx) & (ij[..., 1] >= 0) & (ij[..., 1] < ny)
    ray_index = np.broadcast_to(np.arange(len(o))[:, None], inside.shape)[inside]
    visited = np.unique(ray_index * (nx * ny) + (ij[..., 0] * ny + ij[..., 1])[inside])
    ray_of, cell_of = np.divmod(visited, nx * ny)
    counts = starts[cell_of + 1] - starts[cell_of]
    rays = np.repeat(ray_of, counts)
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    prims = owners[np.repeat(starts[cell_of], counts) + offsets]
    pair = np.unique(rays * len(lo) + prims)  # a primitive in several visited squares: once
    return pair // len(lo), pair % len(lo)


def sun_pairs(points: np.ndarray, sun: np.ndarray, bounds: dict[int, tuple[np.ndarray, np.ndarray]], cell: float = 4.0) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """(point, primitive) pairs whose shadow ray ``points + t sun`` may meet the primitive: the
    point's projection along the sun falls in the primitive's projected bounding box, and the
    point lies below the box's top. Projections are bucketed in ``cell``-metre squares, so each
    primitive looks only at the points of the few squares its projected box covers."""
    slope = sun[:2] / max(sun[2], 1e-6)
    q = points[:, :2] - points[:, 2:3] * slope  # [n, 2] where the shadow ray meets z = 0
    if len(q) == 0:
        return {}
    lo_cell = np.floor(q.min(0) / cell).astype(np.int64)
    ij = np.floor(q / cell).astype(np.int64) - lo_cell  # [n, 2]
    ny = int(ij[:, 1].max()) + 1
    nx = int(ij[:, 0].max()) + 1
    cell_id = ij[:, 0] * ny + ij[:, 1]
    order = np.argsort(cell_id, kind="stable")
    starts = np.searchsorted(cell_id[order], np.arange(nx * ny + 1))  # points of cell k: order[starts[k]:starts[k + 1]]
    pairs = {}
    for kind, (lo, hi) in bounds.items():
        if len(lo) == 0:
            continue
        corners = _corners(lo, hi)  # [P, 8, 3]
        proj = corners[..., :2] - corners[..., 2:3] * slope  # [P, 8, 2]
        plo, phi = proj.min(1), proj.max(1)
        c_lo = np.clip(np.floor(plo / cell).astype(np.int64) - lo_cell, 0, [nx - 1, ny - 1])
        c_hi = np.clip(np.floor(phi / cell).astype(np.int64) - lo_cell, -1, [nx - 1, ny - 1])
        rays, prims = [], []
        for p in np.flatnonzero((c_hi >= c_lo).all(1) & (phi >= q.min(0)).all(1) & (plo <= q.max(0)).all(1)):
            chunks = [order[starts[ix * ny + c_lo[p, 1]] : starts[ix * ny + c_hi[p, 1] + 1]] for ix in range(c_lo[p, 0], c_hi[p, 0] + 1)]
            idx = np.concatenate(chunks)
            idx = idx[(q[idx, 0] >= plo[p, 0]) & (q[idx, 0] <= phi[p, 0]) & (q[idx, 1] >= plo[p, 1]) & (q[idx, 1] <= phi[p, 1]) & (points[idx, 2] < hi[p, 2])]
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
    (terrain left out: the hills are too gentle to shade themselves; water and wires cast none)."""
    bounds = primitive_bounds(scene)
    bounds.pop(KIND_POND)
    lo, hi = bounds[KIND_CAPSULE]
    casters = scene.capsules.role != ROLE_WIRE  # a wire's shadow is a few centimetres wide: not worth its rays
    bounds[KIND_CAPSULE] = (lo[casters], hi[casters])
    caster_index = np.flatnonzero(casters)
    blocked = np.zeros(len(points), dtype=bool)
    dirs = np.broadcast_to(direction, points.shape)
    for kind, (rays, prims) in sun_pairs(points, direction, bounds).items():
        if kind == KIND_CAPSULE:
            prims = caster_index[prims]
        keep = ~blocked[rays]  # already shaded by an earlier kind: no need to test again
        rays, prims = rays[keep], prims[keep]
        if len(rays):
            t = pair_distances(scene, kind, points[rays], dirs[rays], prims, t_min)
            blocked[rays[np.isfinite(t)]] = True
    return blocked
