"""PNG figures of a run (matplotlib, Agg backend): pass rate vs iteration, top view, split images."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

PHASE_NAMES = {"1": "Phase 1 (retrieved)", "2": "Phase 1+2 (searched)", "3": "Phase 1+2+3 (refined)"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)  # files only, never a display
    import matplotlib.pyplot as plt

    return plt


def _to_float_image(image, what: str) -> np.ndarray:
    """``[H, W, 3]`` float32 in [0, 1] from a numpy array / torch tensor (float in [0,1] or uint8)."""
    if hasattr(image, "detach"):
        image = image.detach().cpu().numpy()
    array = np.asarray(image)
    if array.ndim != 3 or array.shape[2] != 3:
        raise ValueError(f"{what}: expected an image [H, W, 3], got shape {array.shape}")
    if array.dtype == np.uint8:
        return array.astype(np.float32) / 255.0
    return np.clip(array.astype(np.float32), 0.0, 1.0)


def make_split_image(query, render, line_width: float = 1.0, line_color=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Diagonal split ``[H, W, 3]`` float32: query in the lower-left triangle, render in the upper-right.

    The diagonal runs from the top-left to the bottom-right corner; pixels whose centre lies within
    ``line_width / 2`` of it are drawn in ``line_color`` (a thin line, 0 disables it).
    """
    query = _to_float_image(query, "query")
    render = _to_float_image(render, "render")
    if query.shape != render.shape:
        raise ValueError(f"query {query.shape} and render {render.shape} must have the same shape")
    height, width = query.shape[:2]
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64) + 0.5  # pixel centres
    # signed distance to the line through (0, 0) and (W, H); positive below it (lower-left)
    signed = (ys * width - xs * height) / np.hypot(width, height)
    out = np.where((signed > 0)[..., None], query, render).astype(np.float32)
    if line_width > 0:
        out[np.abs(signed) <= line_width / 2.0] = np.asarray(line_color, dtype=np.float32)
    return out


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an ``[H, W, 3]`` float image in [0, 1] as PNG."""
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(path, np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0))
    return path


def _finish_pass_rate_axes(ax, curve: dict, legend_fontsize: float | None = None) -> None:
    """Labels, range and legend of a pass-rate-vs-iteration plot (threshold taken from ``curve``)."""
    ax.set_xlabel("refinement iteration")
    ax.set_ylabel(f"pass rate (%) at ({curve['rotation_deg']:g}°, {curve['center']:g})")
    ax.set_ylim(0, 100)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=legend_fontsize)


def _save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` (folders created) and close it."""
    plt = _pyplot()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_pass_rate(curve: dict, path: str | Path, challenging_curve: dict | None = None) -> Path:
    """Pass rate (%) vs refinement iteration at the curve's threshold."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.plot(curve["iterations"], [100 * v for v in curve["pass_rate"]], label=f"all ({curve['num_queries']})")
    if challenging_curve:
        ax.plot(
            challenging_curve["iterations"],
            [100 * v for v in challenging_curve["pass_rate"]],
            label=f"challenging ({challenging_curve['num_queries']})",
            linestyle="--",
        )
    _finish_pass_rate_axes(ax, curve)
    return _save_figure(fig, path)


def plot_pass_rate_curves(curves: Sequence[tuple[str, dict]], path: str | Path) -> Path:
    """Pass rate (%) vs refinement iteration of several runs, one labelled line each."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    for label, curve in curves:
        ax.plot(curve["iterations"], [100 * v for v in curve["pass_rate"]], label=label)
    _finish_pass_rate_axes(ax, curves[0][1], legend_fontsize=7)
    return _save_figure(fig, path)


def camera_centers_of(qvecs: Sequence, tvecs: Sequence) -> np.ndarray:
    """Camera centres ``[N, 3]`` (``-R^T t``) of COLMAP qvec (wxyz) / tvec lists."""
    import torch

    from ..geometry import camera_center, make_pose, quat_to_rotmat

    if len(qvecs) == 0:
        return np.zeros((0, 3))
    quats = torch.as_tensor(np.asarray(qvecs, dtype=np.float64))  # [N, 4]
    tvecs = torch.as_tensor(np.asarray(tvecs, dtype=np.float64))  # [N, 3]
    return camera_center(make_pose(quat_to_rotmat(quats), tvecs)).numpy()


def plot_top_view(records: list[dict], path: str | Path, database_centers: np.ndarray | None = None) -> Path | None:
    """Top view (x-y) of database centres, query GT centres and estimated centres, one panel per phase.

    Each estimate is joined to its ground truth by an error line. None when there is nothing to draw.
    """
    phases = sorted({k for r in records for k in (r.get("phases") or {})}, key=int)
    with_gt = [r for r in records if r.get("gt")]
    if not phases and database_centers is None:
        return None
    plt = _pyplot()
    panels = max(len(phases), 1)
    fig, axes = plt.subplots(1, panels, figsize=(4.5 * panels, 4.5), dpi=100, squeeze=False)
    gt_by_name = {}
    if with_gt:
        gt_centers = camera_centers_of([r["gt"]["qvec"] for r in with_gt], [r["gt"]["tvec"] for r in with_gt])
        gt_by_name = {r["name"]: c for r, c in zip(with_gt, gt_centers)}
    for ax, phase in zip(axes[0], phases or [None]):
        if database_centers is not None and len(database_centers):
            db = np.asarray(database_centers, dtype=np.float64).reshape(-1, 3)
            ax.scatter(db[:, 0], db[:, 1], s=6, c="0.6", label="database")
        if gt_by_name:
            gt = np.stack(list(gt_by_name.values()))
            ax.scatter(gt[:, 0], gt[:, 1], s=14, c="tab:green", marker="o", label="query GT")
        if phase is not None:
            estimated = [r for r in records if (r.get("phases") or {}).get(phase)]  # failed ones keep completed phases
            if estimated:
                entries = [r["phases"][phase] for r in estimated]
                est = camera_centers_of([e["qvec"] for e in entries], [e["tvec"] for e in entries])
                segments = [
                    [gt_by_name[record["name"]][:2], center[:2]]
                    for record, center in zip(estimated, est)
                    if record["name"] in gt_by_name
                ]
                if segments:  # one collection: thousands of error lines stay fast
                    from matplotlib.collections import LineCollection

                    ax.add_collection(LineCollection(segments, colors="tab:red", linewidths=0.8))
                ax.scatter(est[:, 0], est[:, 1], s=14, c="tab:red", marker="x", label="estimate")
            ax.set_title(PHASE_NAMES.get(phase, f"Phase {phase}"))
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    return _save_figure(fig, path)


__all__ = ["make_split_image", "save_png", "plot_pass_rate", "plot_pass_rate_curves", "plot_top_view", "camera_centers_of"]
