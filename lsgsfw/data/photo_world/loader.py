"""``dataset=synthetic_uav dataset.world=photo``: the photo world, generated and fitted once, then cached.

The photos are cached in ``<cache_dir>/photo-<preset>-<hash>`` (the hash covers the layout and
photo parameters and both generator versions; generation is atomic, as for the Gaussian world).
The map is fitted to the database photos with ``lsgsfw fit`` and cached inside that folder
(:mod:`.map_source`); the per-query map errors that flag challenging queries are cached beside it
(:mod:`.map_errors`). ``lsgsfw fit dataset=synthetic_uav dataset.world=photo`` (``dataset.map_required``
false) loads the photos without a map.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..colmap_dataset import load_colmap_dataset_dir
from ..dataset import Dataset
from ..synthetic_uav.loader import _get, generate_atomically, params_from_config, resolve_cache_dir
from ..synthetic_uav.presets import GENERATOR_VERSION, SyntheticUAVParams
from .generate import META_FILE, generate_photo_world
from .map_errors import ensure_map_errors
from .map_source import resolve_map
from .params import PHOTO_WORLD_VERSION, PhotoWorldParams, photo_cache_hash


def photo_world_dir(cache_dir: Path, preset: str, params: SyntheticUAVParams, photo: PhotoWorldParams) -> Path:
    return Path(cache_dir) / f"photo-{preset}-{photo_cache_hash(params, photo)}"


def is_complete(folder: Path, params: SyntheticUAVParams, photo: PhotoWorldParams) -> bool:
    """The folder holds finished photos of exactly these parameters and generator versions."""
    try:
        meta = json.loads((folder / META_FILE).read_text())
    except (OSError, ValueError):
        return False
    return (
        meta.get("generator_version") == GENERATOR_VERSION and meta.get("photo_world_version") == PHOTO_WORLD_VERSION
        and meta.get("params") == params.to_dict() and meta.get("photo") == json.loads(json.dumps(photo.to_dict()))
    )


def ensure_photo_world(cache_dir: str | Path, preset: str, params: SyntheticUAVParams, photo: PhotoWorldParams) -> Path:
    """The cached photo-world folder of these parameters, rendered (atomically) if it is not there yet."""
    return generate_atomically(
        photo_world_dir(Path(cache_dir), preset, params, photo),
        lambda folder: is_complete(folder, params, photo),
        lambda tmp: generate_photo_world(params, photo, tmp, preset=preset),
    )


def load_photo_world(cfg: Any, photo: PhotoWorldParams | None = None) -> Dataset:
    """The photo-world :class:`Dataset` of a ``SyntheticUAVConfig`` with ``world=photo``.

    With a map, query views carry ``metadata["challenging"]``, ``"bad_region_fraction"`` (also as
    ``"degraded_fraction"``, the Gaussian world's key), ``"map_error"`` (mean colour-matched error of
    the map at the query's pose against its database-day reference), ``"map_psnr_matched"`` (PSNR of
    the colour-matched render there) and ``"map_photo_psnr_matched"`` (the same against the photo); the
    per-region and per-class errors are in the file ``dataset.metadata["synthetic_uav"]["map_errors_path"]``.
    """
    photo = photo or PhotoWorldParams()
    preset, params = params_from_config(cfg)
    root = ensure_photo_world(resolve_cache_dir(cfg), preset, params, photo)
    iterations = _get(cfg, "fit_iterations")
    map_path = resolve_map(root, _get(cfg, "map"), None if iterations is None else int(iterations), required=bool(_get(cfg, "map_required", True)))
    dataset = load_colmap_dataset_dir(
        root, map_path=map_path, query_every=params.query_every, query_offset=params.query_offset, name="synthetic_uav_photo", map_required=map_path is not None
    )
    meta = json.loads((root / META_FILE).read_text())
    missing = sorted({v.name for v in dataset.queries} - set(meta["queries"]))
    if missing:
        raise ValueError(f"{root / META_FILE}: no entry for queries {missing} (the split does not match the generated one)")
    errors = ensure_map_errors(dataset, params.challenging_fraction) if map_path is not None else None
    if errors is not None:
        for view in dataset.queries:
            row = errors["queries"][view.name]
            view.metadata.update({
                "challenging": row["challenging"], "bad_region_fraction": row["bad_region_fraction"], "degraded_fraction": row["bad_region_fraction"],
                "map_error": row["mean_error"], "map_psnr_matched": row["psnr_matched"], "map_photo_psnr_matched": row["photo_psnr_matched"],
            })
    dataset.metadata["synthetic_uav"] = {
        "world": "photo", "preset": preset, "params_hash": meta["params_hash"], "generator_version": meta["generator_version"],
        "photo_world_version": meta["photo_world_version"], "units": meta["units"],
        "num_challenging": None if errors is None else sum(r["challenging"] for r in errors["queries"].values()),
        "map_errors_threshold": None if errors is None else errors["threshold"],
        "map_psnr_matched": None if errors is None else errors["mean_psnr_matched"],
        "map_photo_psnr_matched": None if errors is None else errors["mean_photo_psnr_matched"],
        "map_errors_path": None if errors is None else errors["path"],  # per-region errors, per-class errors, error images
        "photo_meta_path": str(root / META_FILE),  # the days, each query's photometry, the scene
    }
    dataset.metadata["unit"] = "m"
    return dataset
