"""The camera: rays of a pinhole with supersampling and motion blur, and the sensor's effects.

Rays: the ``s x s`` sub-samples of pixel ``(x, y)`` sit at ``(x + (i + 0.5) / s, y + (j + 0.5) / s)``
(their mean is the pixel centre ``(x + 0.5, y + 0.5)``, the project's convention). Directions are
``R^T K^-1 (u, v, 1)``, not normalised, so the ray parameter of a hit is its z-depth. Motion blur:
each sub-sample is taken at its own time of the exposure, the camera centre moved along the
flight by up to half the blur either way (times are shuffled over the sub-samples, so time does
not follow position in the pixel).

Sensor: box filter over the sub-samples, exposure and white balance, radial vignetting, the
response curve (gamma), haze, then signal-dependent noise. JPEG comes when the photo is written.
"""

from __future__ import annotations

import numpy as np

from .shading import Day
from .trace import RayGrid


def subsample_times(s: int) -> np.ndarray:
    """``[s, s]`` exposure times in [-0.5, 0.5] of the sub-sample grid (row j, column i), shuffled
    by a fixed permutation."""
    count = s * s
    order = np.argsort((np.arange(count) * 0.6180339887498949) % 1.0)  # golden-ratio shuffle, deterministic
    times = (np.arange(count) + 0.5) / count - 0.5
    return times[order].reshape(s, s)


def camera_rays(K: np.ndarray, cam_from_world: np.ndarray, grid: RayGrid, motion: np.ndarray | None = None, s: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Origins and directions ``[nv * nu, 3]`` of the grid's rays (float64).

    ``motion [3]``: camera travel over the exposure (world, metres); sub-sample ``(j, i)`` of an
    ``s x s`` supersampled grid is taken at :func:`subsample_times` ``[j, i]``.
    """
    R, t = cam_from_world[:3, :3], cam_from_world[:3, 3]
    centre = -R.T @ t
    x = (grid.u0 + np.arange(grid.nu) * grid.du - K[0, 2]) / K[0, 0]  # [nu]
    y = (grid.v0 + np.arange(grid.nv) * grid.dv - K[1, 2]) / K[1, 1]  # [nv]
    d = x[None, :, None] * R[0] + y[:, None, None] * R[1] + R[2]  # [nv, nu, 3] = R^T (x, y, 1)
    o = np.broadcast_to(centre, d.shape)
    if motion is not None and np.any(motion):
        times = np.tile(subsample_times(s), (grid.nv // s + 1, grid.nu // s + 1))[: grid.nv, : grid.nu]  # [nv, nu]
        o = o + times[..., None] * motion
    return np.ascontiguousarray(o.reshape(-1, 3)), d.reshape(-1, 3)


def box_filter(values: np.ndarray, height: int, width: int, s: int) -> np.ndarray:
    """``[H, W, C]`` mean of the ``s x s`` sub-samples of ``values [H*s * W*s, C]``."""
    c = values.shape[-1]
    return values.reshape(height, s, width, s, c).mean(axis=(1, 3))


def vignette(height: int, width: int, strength: float) -> np.ndarray:
    """``[H, W]`` radial falloff, 1 at the centre and ``1 - strength`` in the corners (cos^4-like)."""
    y, x = np.meshgrid((np.arange(height) + 0.5) / height - 0.5, (np.arange(width) + 0.5) / width - 0.5, indexing="ij")
    r2 = (x * x + y * y) / 0.5
    return 1.0 - strength * r2 * (0.6 + 0.4 * r2)


def develop(radiance: np.ndarray, day: Day, vignetting: float, read_noise: float, shot_noise: float, rng: np.random.Generator) -> np.ndarray:
    """``[H, W, 3]`` float32 photo in [0, 1] from pixel radiance ``[H, W, 3]``."""
    h, w, _ = radiance.shape
    exposed = radiance * day.exposure * np.array(day.white_balance)[None, None] * vignette(h, w, vignetting)[..., None]
    out = np.clip(exposed, 0.0, 1.0) ** day.gamma
    if day.haze > 0:
        out = (1.0 - day.haze) * out + day.haze * np.array(day.sky_horizon)[None, None]
    sigma = np.sqrt(read_noise**2 + shot_noise**2 * out)
    out = out + sigma * rng.standard_normal(out.shape)
    return np.clip(out, 0.0, 1.0).astype(np.float32)
