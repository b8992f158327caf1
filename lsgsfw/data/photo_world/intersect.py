"""Exact ray-primitive intersections, vectorised over ray-primitive pairs (numpy, float64).

Every function takes rays ``o, d [n, 3]`` (``d`` need not be unit length: ``t`` is in units of
``d``, so camera rays with ``d_z = 1`` in camera axes give z-depth) and the primitive of each pair,
and returns the ray parameter ``t [n]`` of the first surface point with ``t > t_min``, ``inf`` where
the ray misses. A ray that starts inside a solid misses it (reflection and shadow rays start just
off a surface, never inside one).
"""

from __future__ import annotations

import numpy as np

BIG = 1e30


def _safe_inverse(x: np.ndarray) -> np.ndarray:
    """1 / x with zeros replaced by a tiny value of the right sign (slab tests on axis-parallel rays)."""
    return 1.0 / np.where(np.abs(x) < 1e-15, np.where(x < 0, -1e-15, 1e-15), x)


def slab_interval(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t_near, t_far) ``[n]`` of rays ``o, d [n, 3]`` through axis-aligned boxes ``lo, hi [n, 3]``
    (empty where t_far < t_near)."""
    inv = _safe_inverse(d)
    t1, t2 = (lo - o) * inv, (hi - o) * inv
    return np.minimum(t1, t2).max(1), np.maximum(t1, t2).min(1)


def ray_boxes(o: np.ndarray, d: np.ndarray, centre: np.ndarray, half: np.ndarray, yaw: np.ndarray, z0: np.ndarray, z1: np.ndarray, t_min: float = 0.0) -> np.ndarray:
    """``t [n]`` on boxes rotated by ``yaw [n]`` about z (``centre, half [n, 2]``, ``z0, z1 [n]``)."""
    c, s = np.cos(yaw), np.sin(yaw)
    ox, oy = o[:, 0] - centre[:, 0], o[:, 1] - centre[:, 1]
    local_o = np.column_stack([c * ox + s * oy, -s * ox + c * oy, o[:, 2]])
    local_d = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
    lo = np.column_stack([-half, z0])
    hi = np.column_stack([half, z1])
    near, far = slab_interval(local_o, local_d, lo, hi)
    return np.where((far >= near) & (near > t_min), near, np.inf)


def _first_root(a: np.ndarray, b: np.ndarray, c: np.ndarray, t_min: float) -> np.ndarray:
    """Smaller root of ``a t^2 + 2 b t + c = 0`` (``a > 0``) where it exceeds ``t_min``, else inf."""
    disc = b * b - a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    return np.where((disc >= 0) & (t > t_min), t, np.inf)


def ray_ellipsoids(o: np.ndarray, d: np.ndarray, centre: np.ndarray, radii: np.ndarray, t_min: float = 0.0) -> np.ndarray:
    """``t [n]`` on axis-aligned ellipsoids ``centre, radii [n, 3]``."""
    p = (o - centre) / radii
    q = d / radii
    return _first_root((q * q).sum(1), (p * q).sum(1), (p * p).sum(1) - 1.0, t_min)


def ray_spheres(o: np.ndarray, d: np.ndarray, centre: np.ndarray, radius: np.ndarray, t_min: float = 0.0) -> np.ndarray:
    """``t [n]`` on spheres ``centre [n, 3]``, ``radius [n]``."""
    p = o - centre
    return _first_root((d * d).sum(1), (p * d).sum(1), (p * p).sum(1) - radius * radius, t_min)


def ray_capsules(o: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray, t_min: float = 0.0) -> np.ndarray:
    """``t [n]`` on capsules (segment ``a -> b [n, 3]`` swept by a sphere of ``radius [n]``).

    The capsule is the union of its cylinder body and two end spheres; the first hit of a union
    is the first of the parts' first hits, the body's counted only between the ends.
    """
    axis = b - a
    length2 = (axis * axis).sum(1)
    w = o - a
    # Body: |(w + t d) x axis|^2 = r^2 |axis|^2, a quadratic in t.
    dd, dw, ww = (d * d).sum(1), (d * w).sum(1), (w * w).sum(1)
    da, wa = (d * axis).sum(1), (w * axis).sum(1)
    qa = length2 * dd - da * da
    qb = length2 * dw - wa * da
    qc = length2 * ww - wa * wa - radius * radius * length2
    parallel = qa <= 1e-12 * length2 * dd  # a ray along the axis meets only the end spheres
    body = _first_root(np.where(parallel, 1.0, qa), qb, qc, t_min)
    along = wa + body * da  # [n] position of the body hit along the axis (times |axis|)
    body = np.where(~parallel & (along > 0) & (along < length2), body, np.inf)
    return np.minimum(body, np.minimum(ray_spheres(o, d, a, radius, t_min), ray_spheres(o, d, b, radius, t_min)))


def ray_horizontal_ellipses(o: np.ndarray, d: np.ndarray, centre: np.ndarray, radii: np.ndarray, z: np.ndarray, t_min: float = 0.0) -> np.ndarray:
    """``t [n]`` on horizontal elliptic discs at height ``z [n]`` (``centre, radii [n, 2]``), seen from either side."""
    t = (z - o[:, 2]) * _safe_inverse(d[:, 2])
    x = (o[:, 0] + t * d[:, 0] - centre[:, 0]) / radii[:, 0]
    y = (o[:, 1] + t * d[:, 1] - centre[:, 1]) / radii[:, 1]
    return np.where((x * x + y * y <= 1.0) & (t > t_min) & (np.abs(d[:, 2]) > 1e-12), t, np.inf)


def ray_terrain(o: np.ndarray, d: np.ndarray, terrain, t_min: float = 0.0, iterations: int = 4, newton: int = 3) -> np.ndarray:
    """``t [n]`` on the ground ``z = terrain.height(x, y)`` of rays that go down.

    Fixed-point steps (intersect the plane at the height under the last estimate) bring every
    downward ray of the survey geometry close (the contraction is slope x tan(ray angle) < 1 for
    hills of a few per cent); Newton steps on ``f(t) = z(t) - h(x(t), y(t))`` then make it exact.
    A ray whose last residual is not small (grazing rays over steep hills) misses.
    """
    down = d[:, 2] < -1e-12
    inv_down = 1.0 / np.where(down, -d[:, 2], 1.0)
    if terrain.heights is None:
        return np.where(down & (o[:, 2] * inv_down > t_min), o[:, 2] * inv_down, np.inf)
    lo, hi = terrain.z_range
    t = (o[:, 2] - 0.5 * (lo + hi)) * inv_down
    for _ in range(iterations):
        t = np.maximum((o[:, 2] - terrain.height(o[:, 0] + t * d[:, 0], o[:, 1] + t * d[:, 1])) * inv_down, 0.0)
    for _ in range(newton):
        h, gx, gy = terrain.height_and_gradient(o[:, 0] + t * d[:, 0], o[:, 1] + t * d[:, 1])
        f = o[:, 2] + t * d[:, 2] - h
        df = d[:, 2] - gx * d[:, 0] - gy * d[:, 1]
        t = t - f / np.where(np.abs(df) > 1e-12, df, -1e-12)
    converged = np.abs(f) < 1e-2 * np.maximum(1.0, np.abs(d[:, 2]))  # the step before the last: quadratic convergence
    return np.where(down & converged & (t > t_min), t, np.inf)
