"""The numba kernels as two ``torch.autograd.Function`` nodes: projection and tile compositing.

``ProjectPairs``: map + poses -> per visible (pose, Gaussian) pair the screen-space Gaussian
(means2d, conic, opacity, colour, depth); backward to the map and the poses.
``CompositeTiles``: screen-space Gaussians -> accumulated ``[B, H, W, 5]`` (colour, depth, alpha);
backward to the screen-space Gaussians. Tensors cross to numba as numpy views (CPU, no copy).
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


def float64_rows(pair_gauss: np.ndarray, gaussians: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """(row of each pair ``[M]``, the Gaussian arrays as float64) for the projection kernels.

    Those kernels are compiled for float64 only (each dtype costs a compile of tens of seconds):
    float64 maps are passed as they are (rows: ``pair_gauss``); others as the float64 rows of the
    candidate pairs (rows ``0 .. M-1``), gathered once per render and kept for the backward pass.
    """
    if all(g.dtype == np.float64 for g in gaussians):
        return pair_gauss, gaussians
    return np.arange(pair_gauss.shape[0]), tuple(g[pair_gauss].astype(np.float64) for g in gaussians)


class ProjectPairs(torch.autograd.Function):
    """``(means [N, 3], quats [N, 4], scales [N, 3], opacities [N], sh [N, K, 3], poses [B, 4, 4], view)``
    -> ``(means2d [M, 2], conics [M, 3], opacities [M], colors [M, 3], depths [M])`` (float64,
    whatever the map's dtype) of the ``M`` visible pairs, and without gradient ``extents [M, 2]``,
    ``pose_index [M]``, ``gaussian_index [M]`` (pairs ordered by pose, then Gaussian). Uses the SH
    bands that ``sh`` holds."""

    @staticmethod
    def forward(ctx, means, quats, scales, opacities, sh, poses, view: View):
        with KERNEL_LOCK:
            return ProjectPairs._forward(ctx, means, quats, scales, opacities, sh, poses, view)

    @staticmethod
    def _forward(ctx, means, quats, scales, opacities, sh, poses, view):
        m, q, s, o, c = (_np(t) for t in (means, quats, scales, opacities, sh))
        pose_np = _np(poses).astype(np.float64)
        centres = camera_centres(pose_np)
        gain_x, gain_y, slack = view.screen_reach_bounds()
        keep = np.empty((pose_np.shape[0], m.shape[0]), dtype=np.uint8)
        pk.cull_pairs(m, s, o, pose_np, view.fx, view.fy, view.cx, view.cy, view.width, view.height,
                      view.near, view.far, gain_x, gain_y, slack, keep)
        # contiguous: np.nonzero's are strided views (contiguous only for <= 1 pair), a second specialisation
        pair_pose, pair_gauss = (np.ascontiguousarray(a) for a in np.nonzero(keep))
        row_of, gaussians = float64_rows(pair_gauss, (m, q, s, o, c))
        num = pair_pose.shape[0]
        means2d, conics = np.empty((num, 2)), np.empty((num, 3))
        opac2d, depths = np.empty(num), np.empty(num)
        colors, extents = np.empty((num, 3)), np.empty((num, 2))
        visible, basis = np.empty(num, np.uint8), np.empty((num, 16))
        degree = {1: 0, 4: 1, 9: 2, 16: 3}[c.shape[1]]
        pk.project_pairs(
            pair_pose, row_of, *gaussians, degree, pose_np, centres,
            view.fx, view.fy, view.cx, view.cy, *view.limits, view.width, view.height, view.near, view.far,
            view.eps2d, view.antialiased, means2d, conics, opac2d, depths, colors, extents, visible, basis,
        )
        kept = np.flatnonzero(visible)
        pair_pose, pair_gauss, row_of = pair_pose[kept], pair_gauss[kept], row_of[kept]
        ctx.save_for_backward(means, quats, scales, opacities, sh, poses)
        ctx.pairs = (pair_pose, pair_gauss, row_of, gaussians, degree, centres)
        ctx.view = view
        outs = [torch.from_numpy(np.ascontiguousarray(a[kept])) for a in (means2d, conics, opac2d, colors, depths)]
        extras = (torch.from_numpy(extents[kept]), torch.from_numpy(pair_pose), torch.from_numpy(pair_gauss))
        ctx.mark_non_differentiable(*extras)
        return (*outs, *extras)

    @staticmethod
    def backward(ctx, g_means2d, g_conics, g_opac2d, g_colors, g_depths, *_):
        with KERNEL_LOCK:
            return ProjectPairs._backward(ctx, g_means2d, g_conics, g_opac2d, g_colors, g_depths)

    @staticmethod
    def _backward(ctx, g_means2d, g_conics, g_opac2d, g_colors, g_depths):
        means, quats, scales, opacities, sh, poses = ctx.saved_tensors
        pair_pose, pair_gauss, row_of, gaussians, degree, centres = ctx.pairs
        view = ctx.view
        num, dtype = pair_pose.shape[0], means.dtype
        grads_in = [
            np.zeros(shape) if g is None else g.detach().to(torch.float64).contiguous().numpy()
            for g, shape in ((g_means2d, (num, 2)), (g_conics, (num, 3)), (g_opac2d, (num,)), (g_depths, (num,)), (g_colors, (num, 3)))
        ]
        gaussian_grads = any(ctx.needs_input_grad[:5])
        num_coef = (degree + 1) ** 2
        chunks = max(1, min(numba.get_num_threads(), num))
        d_means, d_quats, d_scales = np.empty((num, 3)), np.empty((num, 4)), np.empty((num, 3))
        d_opac, d_sh = np.empty(num), np.empty((num, num_coef, 3))
        d_pose_chunks = np.zeros((chunks, poses.shape[0], 15))
        pk.project_pairs_backward(
            pair_pose, row_of, *gaussians, degree,
            _np(poses).astype(np.float64), centres, view.fx, view.fy, *view.limits, view.eps2d, view.antialiased,
            *grads_in, gaussian_grads, chunks, d_means, d_quats, d_scales, d_opac, d_sh, d_pose_chunks,
            np.empty((num, 16)), np.empty((num, 16)),
        )
        grads = [None] * 7
        n_all = means.shape[0]
        per_gaussian = ((0, d_means, means), (1, d_quats, quats), (2, d_scales, scales), (3, d_opac[:, None], opacities),
                        (4, d_sh.reshape(num, -1), sh))
        for slot, rows, leaf in per_gaussian:
            if ctx.needs_input_grad[slot]:
                total = np.zeros((n_all, rows.shape[1]))
                pk.scatter_rows(rows, pair_gauss, total)
                grads[slot] = torch.from_numpy(total).to(dtype).reshape(leaf.shape)
        if ctx.needs_input_grad[5]:
            grads[5] = _pose_gradient(d_pose_chunks.sum(0), _np(poses).astype(np.float64)).to(poses.dtype)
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


class CompositeTiles(torch.autograd.Function):
    """``(means2d [M, 2], conics [M, 3], opacities [M], colors [M, 3], depths [M], extents [M, 2],
    pose_index [M], num_poses, view, dtype)`` -> ``[B, H, W, 5]`` accumulated colour, depth and
    alpha (``alpha = 1 - T``) in ``dtype`` (the map's), the compositing kernels specialised for it.
    Binning runs in float64, the dtype of :class:`ProjectPairs`' outputs."""

    @staticmethod
    def forward(ctx, means2d, conics, opac2d, colors, depths, extents, pose_index, num_poses: int, view: View,
                dtype: torch.dtype):
        with KERNEL_LOCK:
            return CompositeTiles._forward(ctx, means2d, conics, opac2d, colors, depths, extents, pose_index, num_poses,
                                           view, dtype)

    @staticmethod
    def _forward(ctx, means2d, conics, opac2d, colors, depths, extents, pose_index, num_poses, view, dtype):
        screen = [_np(t) for t in (means2d, conics, opac2d, colors, depths)]
        tile_start, listed_pair = bin_pairs(*screen[:3], screen[4], _np(extents), _np(pose_index), num_poses, view)
        real = _NUMPY_DTYPE[dtype]
        arrays = [a.astype(real, copy=False) for a in screen] + [rk.row_reach(screen[1], screen[2])]
        tiles_x, tiles_y = view.tiles
        out = np.zeros((num_poses, view.height, view.width, 5), real)
        walked = np.zeros((num_poses, view.height, view.width), np.int32)
        rk.composite_forward(tile_start, listed_pair, *arrays, view.tile_size, tiles_x, tiles_y, view.width, view.height,
                             real, out, walked)
        ctx.state = (tile_start, listed_pair, arrays, out, walked, view)
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, grad_out):
        with KERNEL_LOCK:
            return CompositeTiles._backward(ctx, grad_out)

    @staticmethod
    def _backward(ctx, grad_out):
        tile_start, listed_pair, arrays, out, walked, view = ctx.state
        tiles_x, tiles_y = view.tiles
        grad_listed = np.zeros((listed_pair.shape[0], rk.GRADIENT))
        rk.composite_backward(tile_start, listed_pair, *arrays, view.tile_size, tiles_x, tiles_y, view.width, view.height,
                              out.dtype.type, out, walked, _np(grad_out.to(torch.from_numpy(out).dtype)), grad_listed)
        per_pair = np.zeros((arrays[0].shape[0], rk.GRADIENT))
        pk.scatter_rows(grad_listed, listed_pair, per_pair)
        g = torch.from_numpy(per_pair)
        return g[:, 0:2], g[:, 2:5], g[:, 5], g[:, 6:9], g[:, 9], None, None, None, None, None


_NUMPY_DTYPE = {torch.float32: np.float32, torch.float64: np.float64}


def bin_pairs(means2d, conics, opac2d, depths, extents, pose_index, num_poses: int, view: View):
    """(tile_start ``[B tiles + 1]``, listed_pair ``[R]``): each tile's pairs front to back."""
    tiles_x, tiles_y = view.tiles
    num_tiles = num_poses * tiles_x * tiles_y
    order = np.argsort(depths, kind="stable")
    counts = np.empty(order.shape[0], np.int64)
    rk.count_tiles(order, means2d, conics, opac2d, extents, view.tile_size, view.width, view.height, counts)
    offsets = np.cumsum(counts) - counts
    total = int(counts.sum())
    tile_of, pair_of = np.empty(total, np.int64), np.empty(total, np.int64)
    rk.list_tiles(order, pose_index, means2d, conics, opac2d, extents, view.tile_size, tiles_x, tiles_y,
                  view.width, view.height, offsets, tile_of, pair_of)
    tile_start, listed_pair = np.empty(num_tiles + 1, np.int64), np.empty(total, np.int64)
    rk.sort_by_tile(tile_of, pair_of, num_tiles, tile_start, listed_pair)
    return tile_start, listed_pair
