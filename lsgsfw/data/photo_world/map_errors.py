"""Where the fitted map fails, measured: the map rendered at each query's true pose against the
query's view on the database day (``reference/``: the light the map was fitted in, so the other
day's shadows and colours are not counted as the map's error; without it, against the photo).

Per query: the render is colour-matched to the target (per-channel least-squares gain and offset,
so exposure and white balance differences are not counted as map error), the per-pixel error
is the mean absolute difference over the channels, and the image is cut into a grid of regions,
each scored by its mean error over the pixels the map covers (alpha > 0.5). A region is *bad*
when its error exceeds ``relative_threshold`` times the median region error of all queries; a
query's score is its share of bad regions, and the ``challenging_fraction`` of queries with the
highest scores (at least 5 % bad) are flagged ``challenging`` (the paper's subset for the mask
ablation), as the Gaussian world flags those that see most of its degraded regions.
The per-class errors use the photo world's semantic images (glass, water, trees, wires, ...).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..synthetic_uav.degrade import flag_challenging
from .materials import SEMANTIC_NAMES

MAP_ERRORS_VERSION = "3"  # bump when the measurement changes: cached results of another version are not reused
MIN_ALPHA = 0.5  # pixels the map covers less than this are not scored
REGION_GRID = (6, 8)  # rows x columns of regions


@dataclass
class QueryMapError:
    """``error [H, W]`` per-pixel error (nan: map does not cover it), ``regions [R, C]`` mean error
    per region (nan: no covered pixel), ``mean`` over covered pixels, ``psnr`` (dB) of the
    colour-matched render over covered pixels, ``class_errors`` by semantic class."""

    error: np.ndarray
    regions: np.ndarray
    mean: float
    psnr: float
    class_errors: dict[str, float]


def colour_match(render: np.ndarray, photo: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``[H, W, 3]`` render with per-channel gain and offset fitted (least squares) to ``photo`` on ``valid [H, W]``."""
    out = render.copy()
    if valid.sum() < 10:
        return out
    for c in range(3):
        x, y = render[..., c][valid], photo[..., c][valid]
        A = np.column_stack([x, np.ones_like(x)])
        (gain, offset), *_ = np.linalg.lstsq(A, y, rcond=None)
        out[..., c] = gain * render[..., c] + offset
    return out


def region_means(error: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """``[R, C]`` nan-mean of ``error [H, W]`` over a grid of near-equal regions."""
    h, w = error.shape
    rows = np.linspace(0, h, grid[0] + 1).round().astype(int)
    cols = np.linspace(0, w, grid[1] + 1).round().astype(int)
    out = np.full(grid, np.nan)
    for i in range(grid[0]):
        for j in range(grid[1]):
            block = error[rows[i] : rows[i + 1], cols[j] : cols[j + 1]]
            if np.isfinite(block).any():
                out[i, j] = float(np.nanmean(block))
    return out


def query_map_error(photo: np.ndarray, render: np.ndarray, alpha: np.ndarray, semantic: np.ndarray | None, grid: tuple[int, int] = REGION_GRID) -> QueryMapError:
    """The map's error on one query: ``photo, render [H, W, 3]``, ``alpha [H, W]``, ``semantic [H, W]`` or None."""
    valid = alpha > MIN_ALPHA
    matched = colour_match(render, photo, valid)
    error = np.where(valid, np.abs(matched - photo).mean(-1), np.nan)
    classes = {}
    if semantic is not None:
        for k, name in enumerate(SEMANTIC_NAMES):
            sel = (semantic == k) & valid
            if sel.any():
                classes[name] = round(float(error[sel].mean()), 5)
    mean = float(np.nanmean(error)) if valid.any() else float("nan")
    mse = float(np.mean((matched - photo)[valid] ** 2)) if valid.any() else float("nan")
    psnr = 10.0 * np.log10(1.0 / max(mse, 1e-10)) if valid.any() else float("nan")
    return QueryMapError(error, region_means(error, grid), mean, float(psnr), classes)


def challenging_flags(regions: list[np.ndarray], fraction: float, relative_threshold: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(flags ``[Q]``, bad-region share ``[Q]``, threshold) from the queries' region errors."""
    finite = np.concatenate([r[np.isfinite(r)] for r in regions]) if regions else np.zeros(0)
    threshold = relative_threshold * float(np.median(finite)) if len(finite) else float("inf")
    shares = np.array([float(np.mean(np.where(np.isfinite(r), r, np.inf) > threshold)) for r in regions])
    return flag_challenging(shares, fraction), shares, threshold


def map_key(map_path: Path) -> str:
    """12 hex digits naming a map file's current contents (path, size, modification time); the
    cached errors are ``map_errors/<map key>-v<MAP_ERRORS_VERSION>.json``."""
    stat = Path(map_path).stat()
    return hashlib.sha256(f"{Path(map_path).resolve()}|{stat.st_size}|{stat.st_mtime_ns}".encode()).hexdigest()[:12]


def _default_renderer():
    from ...plugin import get_registry

    registry = get_registry()
    return registry.create("renderer", registry.default_config("renderer", "torch"))


@torch.no_grad()
def measure_map_errors(dataset, fraction: float, relative_threshold: float = 1.5, renderer=None, out_dir: Path | None = None) -> dict[str, Any]:
    """Per-query map errors of a loaded photo-world ``dataset`` (its map and queries with poses):
    against the query's database-day reference where the dataset has one (flags and regions come
    from it), and against the photo itself (``photo_*`` keys: the domain gap plus the map's errors).

    Returns ``{"threshold", "grid", "queries": {name: {...}}}``; with ``out_dir`` the per-pixel
    error images are written there as PNG (error x 4, clipped), one per query.
    """
    from ...io.images import read_image, write_image

    renderer = renderer or _default_renderer()
    scene = dataset.load_scene()
    results, regions = {}, []
    for view in dataset.queries:
        out = renderer.render(scene, view.camera, view.cam_from_world.to(scene.dtype))
        render, alpha = out.rgb.clamp(0, 1).numpy().astype(np.float64), out.alpha.numpy()
        stem = Path(view.name).with_suffix(".png").name
        photo = view.load_image().numpy().astype(np.float64)
        reference_path = dataset.root / "reference" / stem
        target = read_image(reference_path).numpy().astype(np.float64) if reference_path.is_file() else photo
        semantic_path = dataset.root / "semantic" / stem
        semantic = np.round(read_image(semantic_path).numpy()[..., 0] * 255).astype(np.uint8) if semantic_path.is_file() else None
        err = query_map_error(target, render, alpha, semantic)
        against_photo = query_map_error(photo, render, alpha, None)
        regions.append(err.regions)
        results[view.name] = {
            "target": "reference" if reference_path.is_file() else "photo",
            "mean_error": round(err.mean, 5), "psnr_matched": round(err.psnr, 3),
            "photo_mean_error": round(against_photo.mean, 5), "photo_psnr_matched": round(against_photo.psnr, 3),
            "coverage": round(float((alpha > MIN_ALPHA).mean()), 4), "regions": np.round(err.regions, 5).tolist(), "class_errors": err.class_errors,
        }
        if out_dir is not None:
            write_image(Path(out_dir) / stem, np.nan_to_num(err.error * 4.0, nan=1.0).astype(np.float32))
    flags, shares, threshold = challenging_flags(regions, fraction, relative_threshold)
    for (name, row), flag, share in zip(results.items(), flags, shares):
        row.update({"challenging": bool(flag), "bad_region_fraction": round(float(share), 5)})
    def mean_of(key: str) -> float | None:
        values = [r[key] for r in results.values() if np.isfinite(r[key])]
        return round(float(np.mean(values)), 3) if values else None

    return {"threshold": threshold, "relative_threshold": relative_threshold, "mean_psnr_matched": mean_of("psnr_matched"), "mean_photo_psnr_matched": mean_of("photo_psnr_matched"), "grid": list(REGION_GRID), "min_alpha": MIN_ALPHA, "queries": results}


def ensure_map_errors(dataset, fraction: float) -> dict[str, Any]:
    """:func:`measure_map_errors` of ``dataset``'s map, cached in ``ROOT/map_errors/<map key>.json``."""
    folder = dataset.root / "map_errors"
    key = f"{map_key(dataset.map_path)}-v{MAP_ERRORS_VERSION}"
    path = folder / f"{key}.json"
    if path.is_file():
        return json.loads(path.read_text())
    errors = measure_map_errors(dataset, fraction, out_dir=folder / key)
    errors["map"] = str(dataset.map_path)
    errors["path"] = str(path)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(errors, indent=1))
    tmp.replace(path)
    return errors
