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
    ax.set_xlabel("refinement iteration (dot: returned best-loss pose)")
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


def pass_rate_points(curve: dict) -> tuple[list[float], list[float]]:
    """The ``(x, y)`` points of a pass-rate curve, y in %: one per refinement iteration, then the
    returned (best-loss) pose one step after the last iteration, when the curve has it."""
    xs = [float(i) for i in curve["iterations"]]
    ys = [100 * v for v in curve["pass_rate"]]
    if curve.get("returned_pass_rate") is not None:
        xs.append(xs[-1] + 1 if xs else 0.0)
        ys.append(100 * curve["returned_pass_rate"])
    return xs, ys


def _plot_curve(ax, curve: dict, label: str, **style) -> None:
    """The history as a line; the returned pose as a marker at its end, joined by a dotted step."""
    xs, ys = pass_rate_points(curve)
    history = len(curve["iterations"])
    (line,) = ax.plot(xs[:history], ys[:history], label=label, **style)
    if len(xs) > history:
        ax.plot(xs[history - 1:], ys[history - 1:], linestyle=":", color=line.get_color())
        ax.plot(xs[-1:], ys[-1:], marker="o", color=line.get_color())


def plot_pass_rate(curve: dict, path: str | Path, challenging_curve: dict | None = None) -> Path:
    """Pass rate (%) vs refinement iteration at the curve's threshold; the dot at the end is the
    returned (best-loss) pose, i.e. the final recall."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    _plot_curve(ax, curve, f"all ({curve['num_queries']})")
    if challenging_curve:
        _plot_curve(ax, challenging_curve, f"challenging ({challenging_curve['num_queries']})", linestyle="--")
    _finish_pass_rate_axes(ax, curve)
    return _save_figure(fig, path)


def plot_pass_rate_curves(curves: Sequence[tuple[str, dict]], path: str | Path) -> Path:
    """Pass rate (%) vs refinement iteration of several runs, one labelled line each (dot: returned pose)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    for label, curve in curves:
        _plot_curve(ax, curve, label)
    _finish_pass_rate_axes(ax, curves[0][1], legend_fontsize=7)
    return _save_figure(fig, path)


def camera_centers_of(qvecs: Sequence, tvecs: Sequence) -> np.ndarray:
    """Camera centres ``[N, 3]`` (``-R^T t``) of COLMAP qvec (wxyz) / tvec lists."""
    from ..geometry import camera_center

    if len(qvecs) == 0:
        return np.zeros((0, 3))
    return camera_center(_poses_of(qvecs, tvecs)).numpy()


#: tangent of the half field of view of the frustum glyphs (x, y): records carry no intrinsics,
#: so every camera is drawn with a 4:3 image of about 53° horizontal field of view
GLYPH_HALF_FOV_TAN = (0.5, 0.375)


def _poses_of(qvecs: Sequence, tvecs: Sequence):
    """``[N, 4, 4]`` float64 cam_from_world tensor of COLMAP qvec (wxyz) / tvec lists."""
    import torch

    from ..geometry import make_pose, quat_to_rotmat

    quats = torch.as_tensor(np.asarray(qvecs, dtype=np.float64)).reshape(-1, 4)
    translations = torch.as_tensor(np.asarray(tvecs, dtype=np.float64)).reshape(-1, 3)
    return make_pose(quat_to_rotmat(quats), translations)


def frustum_segments(qvecs: Sequence, tvecs: Sequence, size: float) -> np.ndarray:
    """Top-view (x-y) frustum glyphs ``[N, 5, 2, 2]``: 5 segments (start, end) per camera.

    Segments 0-3 are the edges of the image rectangle at distance ``size`` in front of the centre
    (top, right, bottom, left); segment 4 is the heading, from the centre to the middle of the
    image's top edge (the direction "up" in the photo points to). Nadir cameras therefore show a
    rectangle with a tick towards the top of their image, oblique ones a trapezoid.
    """
    if len(qvecs) == 0:
        return np.zeros((0, 5, 2, 2))
    poses = _poses_of(qvecs, tvecs).numpy()  # [N, 4, 4]
    world_from_cam = np.transpose(poses[:, :3, :3], (0, 2, 1))  # [N, 3, 3]
    centers = -np.einsum("nij,nj->ni", world_from_cam, poses[:, :3, 3])  # [N, 3]
    ax, ay = GLYPH_HALF_FOV_TAN
    # image corners top-left, top-right, bottom-right, bottom-left and the top-edge middle (camera axes)
    rays_cam = np.array([[-ax, -ay, 1.0], [ax, -ay, 1.0], [ax, ay, 1.0], [-ax, ay, 1.0], [0.0, -ay, 1.0]])  # [5, 3]
    points = centers[:, None, :] + size * np.einsum("nij,kj->nki", world_from_cam, rays_cam)  # [N, 5, 3]
    corners = points[:, :4, :2]  # [N, 4, 2]
    edges = np.stack([corners, np.roll(corners, -1, axis=1)], axis=2)  # [N, 4, 2, 2]
    heading = np.stack([centers[:, :2], points[:, 4, :2]], axis=1)[:, None]  # [N, 1, 2, 2]
    return np.concatenate([edges, heading], axis=1)


def horizontal_errors(records: list[dict], phase: str) -> tuple[list[str], np.ndarray]:
    """Names and ``[N, 2]`` x-y offsets (estimated centre - ground-truth centre) of ``phase``."""
    chosen = [r for r in records if r.get("gt") and (r.get("phases") or {}).get(phase)]
    if not chosen:
        return [], np.zeros((0, 2))
    est = camera_centers_of([r["phases"][phase]["qvec"] for r in chosen], [r["phases"][phase]["tvec"] for r in chosen])
    gt = camera_centers_of([r["gt"]["qvec"] for r in chosen], [r["gt"]["tvec"] for r in chosen])
    return [r["name"] for r in chosen], (est - gt)[:, :2]


def _glyph_size(centers: Sequence[np.ndarray]) -> float:
    """Frustum glyph depth: 4 % of the x-y extent of all drawn centres (1 when they coincide)."""
    stacked = np.concatenate([np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in centers if len(c)] or [np.zeros((1, 3))])
    extent = float(np.max(np.ptp(stacked[:, :2], axis=0)))
    return 0.04 * extent if extent > 0 else 1.0


def _draw_frustums(ax, qvecs, tvecs, size: float, color, label: str, linewidth: float = 0.8) -> None:
    from matplotlib.collections import LineCollection

    segments = frustum_segments(qvecs, tvecs, size).reshape(-1, 2, 2)
    if len(segments):
        ax.add_collection(LineCollection(segments, colors=color, linewidths=linewidth, label=label))


def _overview_panel(ax, records: list[dict], phase: str | None, database: dict, size: float, unit: str) -> None:
    """All cameras as frustums (database grey, ground truth green, estimates red) and error lines."""
    from matplotlib.collections import LineCollection

    if database["qvecs"]:
        _draw_frustums(ax, database["qvecs"], database["tvecs"], size, "0.6", "database", 0.5)
    elif database["centers"] is not None and len(database["centers"]):
        ax.scatter(database["centers"][:, 0], database["centers"][:, 1], s=6, c="0.6", label="database")
    with_gt = [r for r in records if r.get("gt")]
    if with_gt:
        _draw_frustums(ax, [r["gt"]["qvec"] for r in with_gt], [r["gt"]["tvec"] for r in with_gt], size, "tab:green", "query GT")
    if phase is not None:
        estimated = [r for r in records if (r.get("phases") or {}).get(phase)]  # failed ones keep completed phases
        if estimated:
            entries = [r["phases"][phase] for r in estimated]
            _draw_frustums(ax, [e["qvec"] for e in entries], [e["tvec"] for e in entries], size, "tab:red", "estimate")
            names, offsets = horizontal_errors(records, phase)
            if names:
                gt = camera_centers_of([r["gt"]["qvec"] for r in with_gt if r["name"] in set(names)],
                                       [r["gt"]["tvec"] for r in with_gt if r["name"] in set(names)])[:, :2]
                ax.add_collection(LineCollection(np.stack([gt, gt + offsets], axis=1), colors="tab:red", linewidths=0.8))
        ax.set_title(PHASE_NAMES.get(phase, f"Phase {phase}"))
    ax.autoscale_view()
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def _error_panel(ax, records: list[dict], phase: str, unit: str, pass_center: float | None) -> None:
    """The x-y error of each estimate around its ground truth at the origin, zoomed to the errors."""
    names, offsets = horizontal_errors(records, phase)
    ax.axhline(0, color="0.8", linewidth=0.6)
    ax.axvline(0, color="0.8", linewidth=0.6)
    if names:
        ax.scatter(offsets[:, 0], offsets[:, 1], s=14, c="tab:red", marker="x")
        worst = int(np.argmax(np.linalg.norm(offsets, axis=1)))
        ax.annotate(names[worst], offsets[worst], fontsize=7, xytext=(3, 3), textcoords="offset points")
        reach = float(np.max(np.abs(offsets))) * 1.2 or 1.0
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        if pass_center is not None and pass_center < reach:
            import matplotlib.patches as patches

            ax.add_patch(patches.Circle((0, 0), pass_center, fill=False, linestyle="--", color="tab:blue",
                                        label=f"{pass_center:g} {unit}"))
            ax.legend(loc="lower right", fontsize=7)
    ax.set_title(f"{PHASE_NAMES.get(phase, f'Phase {phase}')}: x-y error", fontsize=9)
    ax.set_xlabel(f"Δx ({unit})")
    ax.set_ylabel(f"Δy ({unit})")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)


def plot_top_view(records: list[dict], path: str | Path, database_centers: np.ndarray | None = None, *,
                  database_poses: Sequence[tuple[Sequence[float], Sequence[float]]] = (), unit: str = "m",
                  pass_center: float | None = None) -> Path | None:
    """Top view (x-y), one column per phase. None when there is nothing to draw.

    Upper row: every camera as a frustum glyph with its heading (:func:`frustum_segments`): the
    database (``database_poses``, (qvec, tvec) pairs; else ``database_centers`` [N, 3] as dots),
    query ground truth and estimates, each estimate joined to its ground truth by an error line.
    Lower row (with ground truth): each estimate's x-y error around its ground truth, zoomed to the
    errors, so that centimetre errors of a refined pose on a kilometre-wide scene can be seen; the
    dashed circle is ``pass_center``.
    """
    phases = sorted({k for r in records for k in (r.get("phases") or {})}, key=int)
    if not phases and database_centers is None and not database_poses:
        return None
    plt = _pyplot()
    has_errors = any(horizontal_errors(records, phase)[0] for phase in phases)
    rows, columns = (2 if has_errors else 1), max(len(phases), 1)
    fig, axes = plt.subplots(rows, columns, figsize=(4.5 * columns, 4.5 * rows), dpi=100, squeeze=False)
    database = {"qvecs": [q for q, _ in database_poses], "tvecs": [t for _, t in database_poses],
                "centers": None if database_centers is None else np.asarray(database_centers, dtype=np.float64).reshape(-1, 3)}
    drawn = [database["centers"] if database["centers"] is not None else np.zeros((0, 3))]
    drawn.append(camera_centers_of([r["gt"]["qvec"] for r in records if r.get("gt")], [r["gt"]["tvec"] for r in records if r.get("gt")]))
    if database_poses:
        drawn.append(camera_centers_of(database["qvecs"], database["tvecs"]))
    size = _glyph_size(drawn)
    for column, phase in enumerate(phases or [None]):
        _overview_panel(axes[0][column], records, phase, database, size, unit)
        if has_errors:
            _error_panel(axes[1][column], records, phase, unit, pass_center)
    axes[0][0].legend(loc="best", fontsize=8)
    return _save_figure(fig, path)


def error_cdfs(records: list[dict]) -> dict[str, dict]:
    """Per phase: the sorted errors of the scored queries that completed it, and how many are scored.

    ``{phase: {"rotation_error_deg": [...], "center_error": [...], "num_scored": n}}``; the
    cumulative fraction at the i-th sorted error (0-based) is ``(i + 1) / num_scored``, so a failed
    or missing query keeps the curve below 1, as it is a miss in the recall tables.
    """
    from .metrics import phase_errors, scored_records

    scored = scored_records(records)
    phases = sorted({k for r in scored for k in (r.get("phases") or {})}, key=int)
    out = {}
    for phase in phases:
        errors = [e for e in (phase_errors(r, phase) for r in scored) if e is not None]
        out[phase] = {
            "rotation_error_deg": sorted(e[0] for e in errors),
            "center_error": sorted(e[1] for e in errors),
            "num_scored": len(scored),
        }
    return out


def plot_error_cdf(cdfs: dict[str, dict], path: str | Path, unit: str = "m") -> Path | None:
    """Cumulative distribution (%) of the rotation and translation errors, one line per phase (log x)."""
    if not any(entry["center_error"] for entry in cdfs.values()):
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    for phase, entry in cdfs.items():
        fractions = [100 * (i + 1) / entry["num_scored"] for i in range(len(entry["center_error"]))]
        label = PHASE_NAMES.get(phase, f"Phase {phase}")
        for ax, key in zip(axes, ("rotation_error_deg", "center_error")):
            values = [max(v, 1e-6) for v in entry[key]]  # log axis: an exact pose sits at the left edge
            ax.step(values, fractions, where="post", label=label)
    for ax, what in zip(axes, ("rotation error (°)", f"translation error ({unit})")):
        ax.set_xscale("log")
        ax.set_xlabel(what)
        ax.set_ylabel("queries (%)")
        ax.set_ylim(0, 100)
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(loc="lower right", fontsize=8)
    return _save_figure(fig, path)


__all__ = [
    "make_split_image", "save_png", "plot_pass_rate", "plot_pass_rate_curves", "plot_top_view", "camera_centers_of",
    "frustum_segments", "horizontal_errors", "error_cdfs", "plot_error_cdf", "pass_rate_points",
]
