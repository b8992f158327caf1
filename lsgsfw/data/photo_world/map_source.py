"""The photo world's map: fitted once to its database photos with ``lsgsfw fit``, then cached.

Where the map comes from, in order:

1. ``dataset.map=PATH``: that file (any trained map of this world);
2. ``ROOT/maps/fit-<hash>/map.ply``: a finished earlier fit with the same settings;
3. a new fit: :func:`lsgsfw.fit.run.run_fit` on ``dataset=colmap dataset.root=ROOT`` (the photo
   world is a plain COLMAP folder), written in ``ROOT/maps/fit-<hash>.work`` (a killed fit resumes
   from its checkpoint there) and renamed to ``fit-<hash>`` when done.

Without ``lsgsfw.fit`` the load fails with a line that says how to make or give a map.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any, Callable

from ..dataset import explicit_map

log = logging.getLogger("lsgsfw.data.photo_world")

FIT_RENDERER = "compiled"  # the renderer the cached maps are fitted with (default options): lsgsfw fit's default


class MapUnavailableError(FileNotFoundError):
    """The photo world has no map and none can be fitted here."""


def fit_settings(iterations: int | None) -> dict[str, Any]:
    """What the cached fit depends on besides the photos (hashed into its folder name): the fit's
    options as they resolve now (so changed ``lsgsfw fit`` defaults fit a new map) and the renderer."""
    if _fit_function() is None:
        return {"iterations": iterations, "renderer": FIT_RENDERER}
    from omegaconf import OmegaConf

    cfg = fit_config(Path("."), Path("."), iterations)
    return {key: OmegaConf.to_container(cfg[key], resolve=True) for key in ("fit", "renderer")} | {"seed": int(cfg.seed)}


def fit_dir(root: Path, iterations: int | None) -> Path:
    key = hashlib.sha256(json.dumps(fit_settings(iterations), sort_keys=True).encode()).hexdigest()[:10]
    return Path(root) / "maps" / f"fit-{key}"


def _fit_function() -> Callable[[Any], dict] | None:
    """``lsgsfw.fit.run.run_fit`` when the trainer is installed, else None."""
    if importlib.util.find_spec("lsgsfw.fit") is None or importlib.util.find_spec("lsgsfw.fit.run") is None:
        return None
    from ...fit.run import run_fit

    return run_fit


def fit_config(root: Path, out_dir: Path, iterations: int | None) -> Any:
    """The ``lsgsfw fit`` config of ``dataset=colmap dataset.root=ROOT`` writing into ``out_dir``."""
    from omegaconf import OmegaConf

    from ...config import ColmapDatasetConfig
    from ...fit.config import FitAppConfig
    from ...plugin import get_registry

    cfg = OmegaConf.structured(FitAppConfig)
    cfg.dataset = OmegaConf.structured(ColmapDatasetConfig(root=str(root), map_required=False, map_check=False))
    cfg.renderer = get_registry().default_config("renderer", FIT_RENDERER)
    cfg.output_dir = str(out_dir)
    cfg.progress = sys.stderr.isatty()
    if iterations is not None:
        cfg.fit.iterations = int(iterations)
    return cfg


def fit_map(root: Path, iterations: int | None, fit: Callable[[Any], dict] | None = None) -> Path:
    """Fit the map of the photo world at ``root`` (resumable), cache it; returns its ``map.ply``."""
    fit = fit or _fit_function()
    final = fit_dir(root, iterations)
    if fit is None:
        raise MapUnavailableError(
            f"{root}: the photo world has no map yet and lsgsfw.fit is not installed; fit one with "
            f"`lsgsfw fit dataset=colmap dataset.root={root} hydra.run.dir=OUT` and pass dataset.map=OUT/map.ply"
        )
    work = final.with_name(final.name + ".work")
    work.mkdir(parents=True, exist_ok=True)
    log.info("fitting the photo world's map with lsgsfw fit into %s (once; later loads reuse it)", final)
    fit(fit_config(root, work, iterations))
    if not (work / "map.ply").is_file():
        raise MapUnavailableError(f"{work}: lsgsfw fit finished without writing map.ply")
    try:
        os.rename(work, final)
    except OSError:
        if not (final / "map.ply").is_file():  # not a concurrent fit that finished first
            raise
    return final / "map.ply"


def resolve_map(root: Path, explicit: str | None, iterations: int | None, required: bool, fit: Callable[[Any], dict] | None = None) -> Path | None:
    """The map of the photo world at ``root`` (see module doc); None when not ``required`` and
    there is none yet (``lsgsfw fit`` on this dataset makes one)."""
    if explicit:
        return explicit_map(explicit)
    cached = fit_dir(root, iterations) / "map.ply"
    if cached.is_file():
        return cached
    if not required:
        return None
    return fit_map(root, iterations, fit)
