"""``dataset=synthetic_uav``: generate on first use into a cache, then load like real data.

The cache folder is ``<cache_dir>/<preset>-<hash>`` where the hash covers every generator
parameter and the generator version, so a changed parameter or generator makes a new folder and
an unchanged one is reused. Generation writes into a temporary sibling folder that is renamed
into place when complete: a killed generation never leaves a half-written dataset behind.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any, Callable

from ..colmap_dataset import load_colmap_dataset_dir
from ..dataset import Dataset, explicit_map
from .generate import META_FILE, generate_synthetic_uav
from .presets import GENERATOR_VERSION, SyntheticUAVParams, preset_params

# SyntheticUAVConfig fields that override the preset's parameters of the same name.
OVERRIDE_FIELDS = ("num_gaussians", "image_width", "image_height", "num_frames", "pattern", "altitude", "tilt_deg", "surface_roughness")


def _get(cfg: Any, key: str, default: Any = None) -> Any:
    return cfg.get(key, default) if hasattr(cfg, "get") else getattr(cfg, key, default)


def params_from_config(cfg: Any) -> tuple[str, SyntheticUAVParams]:
    """(preset, parameters) of a ``SyntheticUAVConfig`` (dataclass or DictConfig): the preset's
    parameters with the config's non-null overrides, seed and split applied."""
    preset = str(_get(cfg, "preset", "small"))
    overrides = {key: _get(cfg, key) for key in OVERRIDE_FIELDS}
    overrides["seed"] = int(_get(cfg, "seed", 0))
    overrides["query_every"] = int(_get(cfg, "query_every", 3))
    overrides["query_offset"] = int(_get(cfg, "query_offset", 0))
    params = preset_params(preset, **overrides)
    params.validate()
    return preset, params


def resolve_cache_dir(cfg: Any) -> Path:
    """``cfg.cache_dir``; when it is missing or an unresolved interpolation (a bare dataclass),
    ``$LSGSFW_CACHE/synthetic_uav`` (default ``~/.cache/lsgsfw/synthetic_uav``)."""
    try:
        raw = _get(cfg, "cache_dir")
    except Exception:  # an interpolation that cannot be resolved outside the full config
        raw = None
    if raw is None or "${" in str(raw):
        base = os.environ.get("LSGSFW_CACHE") or str(Path.home() / ".cache" / "lsgsfw")
        return Path(base) / "synthetic_uav"
    return Path(str(raw)).expanduser()


def dataset_dir(cache_dir: Path, preset: str, params: SyntheticUAVParams) -> Path:
    return Path(cache_dir) / f"{preset}-{params.cache_hash()}"


def is_complete(folder: Path, params: SyntheticUAVParams) -> bool:
    """The folder holds a finished dataset of exactly these parameters and this generator version."""
    meta_path = folder / META_FILE
    if not meta_path.is_file():
        return False
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        return False
    return meta.get("generator_version") == GENERATOR_VERSION and meta.get("params") == params.to_dict()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_temporaries(target: Path) -> None:
    """Delete temporary folders of ``target`` left by generations whose process is gone."""
    for tmp in target.parent.glob(f".tmp-{target.name}-*"):
        try:
            pid = int(tmp.name.rsplit("-", 2)[-2])
        except ValueError:
            continue
        if not _pid_alive(pid):
            shutil.rmtree(tmp, ignore_errors=True)


def generate_atomically(target: Path, complete: Callable[[Path], bool], generate: Callable[[Path], Any]) -> Path:
    """``target`` once ``complete(target)``: else ``generate(tmp)`` into a temporary sibling folder
    that is renamed into place when done (a killed generation leaves no half-written dataset, and
    of two concurrent generations the first rename wins)."""
    if complete(target):
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(target)
    tmp = target.parent / f".tmp-{target.name}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        generate(tmp)
        if target.exists() and not complete(target):
            shutil.rmtree(target)  # an incompatible leftover (e.g. written by hand): replace it
        try:
            os.rename(tmp, target)
        except OSError:
            if not complete(target):  # not a concurrent generation that finished first
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return target


def ensure_generated(cache_dir: str | Path, preset: str, params: SyntheticUAVParams, renderer: Any = None) -> Path:
    """The cached dataset folder of ``params``, generated (atomically) if it is not there yet."""
    return generate_atomically(
        dataset_dir(Path(cache_dir), preset, params),
        lambda folder: is_complete(folder, params),
        lambda tmp: generate_synthetic_uav(params, tmp, renderer=renderer, preset=preset),
    )


def load_synthetic_uav(cfg: Any, renderer: Any = None) -> Dataset:
    """The synthetic UAV :class:`Dataset` of a ``SyntheticUAVConfig`` (generated on first use).

    Query views carry ``metadata["challenging"]`` (and ``"degraded_fraction"``, the share of the
    image showing badly reconstructed regions); ``dataset.metadata["synthetic_uav"]`` names the
    preset, parameter hash, generator version and the ground-truth map ``gt_map_path``.
    """
    if str(_get(cfg, "world", "gaussian")) == "photo":
        from ..photo_world import load_photo_world  # the ray-cast world: its own generator and cache

        return load_photo_world(cfg)
    preset, params = params_from_config(cfg)
    root = ensure_generated(resolve_cache_dir(cfg), preset, params, renderer=renderer)
    explicit = _get(cfg, "map", None)  # e.g. the world's gt_map.ply, or a map a user trained on its photos
    map_path = explicit_map(explicit) if explicit else root / "map.ply"
    dataset = load_colmap_dataset_dir(root, map_path=map_path, query_every=params.query_every, query_offset=params.query_offset, name="synthetic_uav")
    meta = json.loads((root / META_FILE).read_text())
    for view in dataset.queries:
        info = meta["queries"].get(view.name)
        if info is None:
            raise ValueError(f"{root / META_FILE}: no entry for query {view.name!r} (the split does not match the generated one)")
        view.metadata.update({"challenging": bool(info["challenging"]), "degraded_fraction": float(info["degraded_fraction"])})
    dataset.metadata["synthetic_uav"] = {
        "preset": preset,
        "params_hash": meta["params_hash"],
        "generator_version": meta["generator_version"],
        "gt_map_path": str(root / "gt_map.ply"),
        "units": meta["units"],
        "num_challenging": meta["num_challenging"],
    }
    dataset.metadata["unit"] = "m" if meta["units"] == "metres" else str(meta["units"])
    return dataset
