"""The numba kernels as one ``torch.autograd.Function``: map + poses + background -> rgb, depth, alpha.

Its steps: :func:`project` (map + poses -> per visible (pose, Gaussian) pair the screen-space
Gaussian: means2d, conic, opacity, colour, depth), :func:`bin_pairs` (each tile's pairs front to
back), the compositing kernels (which write the outputs), and backward through them. Tensors cross
to numba as numpy views (CPU, no copy).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numba
import numpy as np
import torch

from . import project_kernels as pk
from . import raster_kernels as rk

KERNEL_LOCK = threading.Lock()  # the workqueue threading layer must not be entered by two threads at once


@dataclass(frozen=True)
class View:
    """Everything about the camera and the options that the kernels take as constants."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    near: float
    far: float
    eps2d: float
    antialiased: bool
    tile_size: int

    @property
    def limits(self) -> tuple[float, float, float, float]:
        """(x/z max, x/z min, y/z max, y/z min) of the projection Jacobian: 1.3x the half field of
        view, accounting for the principal point (gsplat's clamp, as ``renderer=torch``)."""
        tan_fovx, tan_fovy = 0.5 * self.width / self.fx, 0.5 * self.height / self.fy
        return (
            (self.width - self.cx) / self.fx + 0.3 * tan_fovx,
            -(self.cx / self.fx + 0.3 * tan_fovx),
            (self.height - self.cy) / self.fy + 0.3 * tan_fovy,
            -(self.cy / self.fy + 0.3 * tan_fovy),
        )

    def screen_reach_bounds(self) -> tuple[float, float, float]:
        """(gain_x, gain_y, slack): a Gaussian of 3D reach ``R`` at depth ``z`` reaches at most
        ``gain R / z + slack`` pixels from its projected centre (``|J row| <= f / z sqrt(1 + lim^2)``)."""
        lx_max, lx_min, ly_max, ly_min = self.limits
        gain_x = self.fx * math.sqrt(1.0 + max(lx_max, -lx_min) ** 2)
        gain_y = self.fy * math.sqrt(1.0 + max(ly_max, -ly_min) ** 2)
        return gain_x, gain_y, pk.EXTENT_MAX_SIGMA * math.sqrt(self.eps2d) + 1.0

    @property
    def tiles(self) -> tuple[int, int]:
        """(tiles_x, tiles_y) of one image."""
        return -(-self.width // self.tile_size), -(-self.height // self.tile_size)


def _np(t: torch.Tensor) -> np.ndarray:
    """Contiguous numpy view (a copy only if ``t`` is not contiguous)."""
    return t.detach().contiguous().numpy()


def camera_centres(poses: np.ndarray) -> np.ndarray:
    """``[B, 3]`` float64 camera centres ``-R^T t`` of ``poses [B, 4, 4]``."""
    R, t = poses[:, :3, :3].astype(np.float64), poses[:, :3, 3].astype(np.float64)
    return -np.einsum("bij,bi->bj", R, t)


@dataclass
class Projection:
    """The visible (pose, Gaussian) pairs ``[M]`` of a render, ordered by pose, then Gaussian.

    Screen space (float64): ``means2d [M, 2]``, ``conics [M, 3]``, ``opacities [M]``, ``colors [M, 3]``,
    ``depths [M]``, ``extents [M, 2]`` (half sizes of the alpha >= 1/255 box). ``pose_index``,
    ``gaussian_index [M]``: the pair's pose and Gaussian; ``gaussians`` the map's arrays (its own
    dtype), ``degree`` the SH degree, ``centres [B, 3]`` the camera centres: what the backward pass
    needs.
    """

    means2d: np.ndarray
    conics: np.ndarray
    opacities: np.ndarray
    colors: np.ndarray
    depths: np.ndarray
    extents: np.ndarray
    pose_index: np.ndarray
    gaussian_index: np.ndarray
    gaussians: tuple[np.ndarray, ...]
    degree: int
    centres: np.ndarray


def project(m, q, s, o, c, poses: np.ndarray, view: View) -> Projection:
    """Cull and project the map (numpy ``means [N, 3]``, ``quats [N, 4]``, ``scales [N, 3]``,
    ``opacities [N]``, ``sh [N, K, 3]``, one dtype) for ``poses [B, 4, 4]`` (float64)."""
    centres = camera_centres(poses)
    gain_x, gain_y, slack = view.screen_reach_bounds()
    keep = np.empty((poses.shape[0], m.shape[0]), dtype=np.uint8)
    pk.cull_pairs(m, s, o, poses, view.fx, view.fy, view.cx, view.cy, view.width, view.height,
                  view.near, view.far, gain_x, gain_y, slack, keep)
    pair_pose, pair_gauss = pk.kept_pairs(keep)
    num = pair_pose.shape[0]
    means2d, conics = np.empty((num, 2)), np.empty((num, 3))
    opac2d, depths = np.empty(num), np.empty(num)
    colors, extents = np.empty((num, 3)), np.empty((num, 2))
    visible = np.empty(num, np.uint8)
    degree = {1: 0, 4: 1, 9: 2, 16: 3}[c.shape[1]]
    chunks = max(1, min(numba.get_num_threads(), num))
    pk.project_pairs(
        pair_pose, pair_gauss, m, q, s, o, c, degree, poses, centres,
        view.fx, view.fy, view.cx, view.cy, *view.limits, view.width, view.height, view.near, view.far,
        view.eps2d, view.antialiased, chunks, means2d, conics, opac2d, depths, colors, extents, visible,
    )
    kept = pk.compact_visible(visible, pair_pose, pair_gauss, means2d, conics, opac2d, depths, colors, extents)
    return Projection(means2d[:kept], conics[:kept], opac2d[:kept], colors[:kept], depths[:kept], extents[:kept],
                      pair_pose[:kept], pair_gauss[:kept], (m, q, s, o, c), degree, centres)


def project_backward(proj: Projection, g_pairs: np.ndarray, poses: np.ndarray, view: View, gaussian_grads: bool):
    """(per-pair Gaussian gradients ``(means [M, 3], quats [M, 4], scales [M, 3], opacities [M], sh [M,
    K, 3])`` (meaningful only when ``gaussian_grads``), pose gradient ``[B, 15]``) from the per-pair
    screen-space gradient ``g_pairs [M, 10]`` (float64, columns as ``raster_kernels.GRADIENT``)."""
    num = proj.pose_index.shape[0]
    num_coef = (proj.degree + 1) ** 2
    chunks = max(1, min(numba.get_num_threads(), num))
    d_means, d_quats, d_scales = np.empty((num, 3)), np.empty((num, 4)), np.empty((num, 3))
    d_opac, d_sh = np.empty(num), np.empty((num, num_coef, 3))
    d_pose_chunks = np.zeros((chunks, poses.shape[0], 15))
    pk.project_pairs_backward(
        proj.pose_index, proj.gaussian_index, *proj.gaussians, proj.degree, poses, proj.centres, view.fx, view.fy,
        *view.limits, view.eps2d, view.antialiased, proj.colors, g_pairs, gaussian_grads, chunks, d_means, d_quats,
        d_scales, d_opac, d_sh, d_pose_chunks,
    )
    return (d_means, d_quats, d_scales, d_opac, d_sh), d_pose_chunks.sum(0)


class RenderGaussians(torch.autograd.Function):
    """``(means [N, 3], quats [N, 4], scales [N, 3], opacities [N], sh [N, K, 3], poses [B, 4, 4],
    background [3], view, dtype, needed_tiles)`` -> ``rgb [B, H, W, 3]``, ``depth [B, H, W]``, ``alpha [B, H,
    W]`` in ``dtype`` (the map's; the compositing kernels are specialised for it) and, without gradient,
    the number of visible pairs (a 0-d int64 tensor). ``needed_tiles`` (:func:`bin_pairs`; None: all)
    leaves the other tiles as the background. One autograd node for the whole render: the
    kernels write the outputs and take their gradients, so no tensor code assembles either. Uses the
    SH bands that ``sh`` holds; gradients to the map, the poses and the background."""

    @staticmethod
    def forward(ctx, means, quats, scales, opacities, sh, poses, background, view: View, dtype: torch.dtype,
                needed_tiles: np.ndarray | None = None):
        with KERNEL_LOCK:
            return RenderGaussians._forward(ctx, means, quats, scales, opacities, sh, poses, background, view, dtype,
                                            needed_tiles)

    @staticmethod
    def _forward(ctx, means, quats, scales, opacities, sh, poses, background, view, dtype, needed_tiles):
        pose_np = _np(poses).astype(np.float64)
        proj = project(*(_np(t) for t in (means, quats, scales, opacities, sh)), pose_np, view)
        tile_start, listed_pair = bin_pairs(proj.means2d, proj.conics, proj.opacities, proj.depths, proj.extents,
                                            proj.pose_index, pose_np.shape[0], view, needed_tiles)
        real = _NUMPY_DTYPE[dtype]
        records = np.empty((proj.depths.shape[0], rk.FRAGMENT), real)
        rk.pair_records(proj.means2d, proj.conics, proj.opacities, proj.colors, proj.depths, records)
        fragments = np.empty((listed_pair.shape[0], rk.FRAGMENT), real)
        rk.pack_fragments(listed_pair, records, fragments)
        bg = _np(background).astype(real)
        tiles_x, tiles_y = view.tiles
        B, H, W = pose_np.shape[0], view.height, view.width
        out, walked = np.empty((B, H, W, 5), real), np.empty((B, H, W), np.int32)
        rgb, depth, alpha = np.empty((B, H, W, 3), real), np.empty((B, H, W), real), np.empty((B, H, W), real)
        rk.composite_forward(tile_start, fragments, bg, view.tile_size, tiles_x, tiles_y, W, H, real, out,
                             walked, rgb, depth, alpha)
        ctx.state = (proj, tile_start, listed_pair, fragments, bg, out, walked, depth, pose_np, view)
        inputs = (means, quats, scales, opacities, sh, poses, background)
        ctx.shapes, ctx.dtypes = tuple(t.shape for t in inputs), tuple(t.dtype for t in inputs)
        num_visible = torch.tensor(proj.pose_index.shape[0])
        ctx.mark_non_differentiable(num_visible)
        return torch.from_numpy(rgb), torch.from_numpy(depth), torch.from_numpy(alpha), num_visible

    @staticmethod
    def backward(ctx, g_rgb, g_depth, g_alpha, _):
        with KERNEL_LOCK:
            return RenderGaussians._backward(ctx, g_rgb, g_depth, g_alpha)

    @staticmethod
    def _backward(ctx, g_rgb, g_depth, g_alpha):
        proj, tile_start, listed_pair, fragments, bg, out, walked, depth, pose_np, view = ctx.state
        real = out.dtype.type
        image = out.shape[:3]
        grads_out = [np.zeros(shape, real) if g is None else _np(g.to(torch.from_numpy(out).dtype))
                     for g, shape in ((g_rgb, image + (3,)), (g_depth, image), (g_alpha, image))]
        tiles_x, tiles_y = view.tiles
        grad_listed = np.empty((listed_pair.shape[0], rk.GRADIENT), real)
        grad_bg = np.empty((tile_start.shape[0] - 1, 3), real)
        rk.composite_backward(tile_start, fragments, bg, view.tile_size, tiles_x, tiles_y, view.width,
                              view.height, real, out, walked, depth, *grads_out, grad_listed, grad_bg)
        g_pairs = np.zeros((proj.pose_index.shape[0], rk.GRADIENT))
        pk.scatter_rows(grad_listed, listed_pair, g_pairs)
        gaussian_grads = any(ctx.needs_input_grad[:5])
        per_pair, d_pose = project_backward(proj, g_pairs, pose_np, view, gaussian_grads)
        grads = [None] * 10
        for slot, rows in enumerate(per_pair):
            if ctx.needs_input_grad[slot]:
                shape = ctx.shapes[slot]
                total = np.zeros((shape[0], math.prod(shape[1:])))
                pk.scatter_rows(rows.reshape(rows.shape[0], total.shape[1]), proj.gaussian_index, total)
                grads[slot] = torch.from_numpy(total).to(ctx.dtypes[slot]).reshape(shape)
        if ctx.needs_input_grad[5]:
            grads[5] = _pose_gradient(d_pose, pose_np).to(ctx.dtypes[5])
        if ctx.needs_input_grad[6]:
            grads[6] = torch.from_numpy(grad_bg.sum(0, dtype=np.float64)).to(ctx.dtypes[6])
        return tuple(grads)


def _pose_gradient(d_pose: np.ndarray, poses: np.ndarray) -> torch.Tensor:
    """``[B, 4, 4]`` gradient of the poses from ``d_pose [B, 15]`` = (d/dW row-major, d/dt, d/dcentre),
    the centre ``c = -W^T t`` being a function of the pose: dW_ij -= t_i dc_j, dt_i -= sum_j W_ij dc_j."""
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    d_R = d_pose[:, :9].reshape(-1, 3, 3)
    d_t = d_pose[:, 9:12]
    d_c = d_pose[:, 12:15]
    d_R = d_R - t[:, :, None] * d_c[:, None, :]
    d_t = d_t - np.einsum("bij,bj->bi", R, d_c)
    out = np.zeros((poses.shape[0], 4, 4))
    out[:, :3, :3] = d_R
    out[:, :3, 3] = d_t
    return torch.from_numpy(out)


_NUMPY_DTYPE = {torch.float32: np.float32, torch.float64: np.float64}


def bin_pairs(means2d, conics, opac2d, depths, extents, pose_index, num_poses: int, view: View,
              needed_tiles: np.ndarray | None = None):
    """(tile_start ``[B tiles + 1]``, listed_pair ``[R]``): each tile's pairs front to back; none in the
    tiles where ``needed_tiles`` ``[B tiles]`` (uint8; None: all needed) is 0, so those render as the background."""
    tiles_x, tiles_y = view.tiles
    num_tiles = num_poses * tiles_x * tiles_y
    if needed_tiles is None:
        needed_tiles = np.ones(num_tiles, np.uint8)
    slots = np.empty(depths.shape[0], np.int64)
    rk.tile_slots(means2d, extents, view.tile_size, view.width, view.height, slots)
    slot_start = np.empty_like(slots)
    total = rk.slot_offsets(rk.depth_order(depths), slots, slot_start)
    tile_of, pair_of = np.empty(total, np.int64), np.empty(total, np.int64)
    rk.list_tiles(pose_index, means2d, conics, opac2d, extents, view.tile_size, tiles_x, tiles_y, view.width,
                  view.height, needed_tiles, slot_start, tile_of, pair_of)
    tile_start, listed_pair = np.empty(num_tiles + 1, np.int64), np.empty(total, np.int64)
    rk.sort_by_tile(tile_of, pair_of, num_tiles, tile_start, listed_pair)
    return tile_start, listed_pair[: tile_start[-1]]
