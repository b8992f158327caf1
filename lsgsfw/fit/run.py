"""``lsgsfw fit``: fit a 3DGS map to a dataset's database views and write ``OUT/map.ply``.

Steps: check the settings, build the renderer (registry), load the dataset (a map is not needed),
load the database images, initialise (or resume from ``OUT/checkpoints/checkpoint.pt``), train with
a progress bar and checkpoints, then write the map, the curves and ``fit_summary.json`` with the
PSNR / SSIM of the map at the query poses (queries are never trained on).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from ..errors import ConfigError, UserError
from ..io.atomic import replacing, write_json_atomic
from ..io.ply import write_ply
from ..types import View
from .checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from .evaluate import mean_scores, score_views
from .init import initialise, scene_extent
from .plots import plot_curves
from .trainer import NoGaussianGradients, NonFiniteTraining, Trainer, TrainerInputs

log = logging.getLogger("lsgsfw.fit")


def check_fit_config(cfg: DictConfig) -> None:
    """Choice-valued settings (fit.*, dataset, renderer) inside their choices, and sane numbers."""
    from ..config_checks import check_choices, framework_schemas
    from ..plugin import get_plugin_system
    from .config import FitOptions

    registry = get_plugin_system().registry
    schemas = {key: schema for key, schema in framework_schemas(cfg).items() if key == "dataset"}
    schemas["fit"] = FitOptions
    if cfg.renderer.get("name") in registry.names("renderer"):
        schemas["renderer"] = registry.get("renderer", cfg.renderer.name).schema
    check_choices(cfg, schemas)
    fit = cfg.fit
    rules = {  # key: (valid, what it must be); NaN fails every comparison, so it is refused too
        "iterations": (fit.iterations >= 1, "at least 1"),
        "densify.max_gaussians": (fit.densify.max_gaussians >= 1, "at least 1"),
        "depth_weight": (fit.depth_weight >= 0, "at least 0 (0: no depth term)"),
        "ssim_weight": (0.0 <= fit.ssim_weight <= 1.0, "in [0, 1]"),
        "densify.every": (fit.densify.every >= 1, "at least 1"),
        "densify.stop_fraction": (0.0 <= fit.densify.stop_fraction <= 1.0, "in [0, 1]"),
        **{f"lr.{name}": (0.0 <= rate < float("inf"), "finite and at least 0") for name, rate in fit.lr.items()},
    }
    for key, (valid, rule) in rules.items():
        if not valid:
            raise ConfigError(f"fit.{key}={OmegaConf.select(fit, key)}: must be {rule}")


def build_renderer(cfg: DictConfig):
    from ..plugin import get_plugin_system

    try:
        return get_plugin_system().registry.create("renderer", cfg.renderer)
    except UserError:
        raise
    except ValueError as error:
        raise ConfigError(f"renderer={cfg.renderer.name}: {error}") from error


def open_fit_dataset(cfg: DictConfig):
    """The dataset of ``cfg`` (with ``dataset.map_required`` false, as conf/fit.yaml sets)."""
    from ..data import load_dataset

    try:
        return load_dataset(cfg.dataset)
    except UserError:
        raise
    except ValueError as error:
        message = str(error)
        raise ConfigError(message if f"dataset={cfg.dataset.name}" in message else f"dataset={cfg.dataset.name}: {message}") from error


def training_views(dataset) -> tuple[list[View], list[torch.Tensor]]:
    """The database views with poses and their images; UserError when there are none."""
    views = [view for view in dataset.database if view.cam_from_world is not None]
    if not views:
        raise UserError(f"dataset {dataset.name} ({dataset.root}) has no database images with poses to fit a map to")
    images = []
    for view in views:
        image = view.load_image().float()
        if tuple(image.shape) != (view.camera.height, view.camera.width, 3):
            raise UserError(f"{dataset.root}: image {view.name} is {tuple(image.shape)}, its camera says {view.camera.height}x{view.camera.width}x3")
        images.append(image)
    return views, images


def checkpoint_settings(cfg: DictConfig) -> dict[str, Any]:
    """The settings a checkpoint must share with the run that resumes it."""
    return {key: OmegaConf.to_container(cfg[key], resolve=True) for key in ("fit", "dataset", "renderer")} | {"seed": int(cfg.seed)}


def run_fit(cfg: DictConfig) -> dict[str, Any]:
    """Fit the map of ``cfg`` (a FitAppConfig) and write the outputs; returns the summary."""
    from ..plugin import get_plugin_system
    from ..runtime import configure_process

    get_plugin_system()
    check_fit_config(cfg)
    configure_process(int(cfg.num_threads))
    torch.manual_seed(int(cfg.seed))
    renderer = build_renderer(cfg)
    dataset = open_fit_dataset(cfg)
    views, images = training_views(dataset)
    out_dir = Path(cfg.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    inputs = TrainerInputs(views, images, renderer, scene_extent(views), int(cfg.seed))
    trainer, init_source = _start_or_resume(cfg, dataset, inputs, out_dir)
    checkpoint_path = out_dir / "checkpoints" / CHECKPOINT_NAME
    settings = checkpoint_settings(cfg)
    last_good = {"iteration": trainer.iteration}

    def save(t: Trainer) -> None:
        save_checkpoint(checkpoint_path, {"trainer": t.state_dict(), "settings": settings, "init_source": init_source})
        last_good["iteration"] = t.iteration
        write_json_atomic(out_dir / "fit_curves.json", [vars(p) for p in t.curves], indent=0)  # to watch a long fit

    try:
        _train_with_progress(trainer, cfg, save)
    except NonFiniteTraining as error:
        kept = f"the last good checkpoint is {checkpoint_path} (iteration {last_good['iteration']})" if checkpoint_path.is_file() else "no checkpoint was written yet"
        raise UserError(f"training stopped: {error}; {kept}; try lower fit.lr values") from error
    except NoGaussianGradients as error:
        raise UserError(f"renderer={cfg.renderer.name}: {error}; lsgsfw fit needs a renderer with Gaussian gradients") from error
    return _write_outputs(cfg, dataset, trainer, init_source, out_dir)


def _start_or_resume(cfg: DictConfig, dataset, inputs: TrainerInputs, out_dir: Path) -> tuple[Trainer, str]:
    state = load_checkpoint(out_dir / "checkpoints" / CHECKPOINT_NAME, checkpoint_settings(cfg))
    if state is not None:
        log.info("resuming from %s at iteration %d", out_dir / "checkpoints" / CHECKPOINT_NAME, state["trainer"]["iteration"])
        return Trainer.from_state(inputs, cfg.fit, state["trainer"]), str(state["init_source"])
    generator = torch.Generator().manual_seed(int(cfg.seed))
    try:
        init = initialise(dataset.load_points(), inputs.views, cfg.fit.init, int(cfg.fit.sh_degree), generator,
                          max_gaussians=int(cfg.fit.densify.max_gaussians), images=inputs.images)
    except ValueError as error:
        raise ConfigError(str(error)) from error
    origin = {"points": "the dataset's sparse points", "triangulated": "points triangulated from the database photos"}
    log.info("initialised %d Gaussians from %s", len(init.params), origin.get(init.source, "random points in the frusta"))
    # the points the map starts from, where they are measured (sparse or triangulated): the depth term's targets
    points = init.params.means.detach().clone() if init.source in ("points", "triangulated") else None
    return Trainer(inputs, cfg.fit, init.params, depth_points=points), init.source


def _train_with_progress(trainer: Trainer, cfg: DictConfig, save) -> None:
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=int(cfg.fit.iterations), initial=trainer.iteration, desc="fit", unit="it", dynamic_ncols=True)

    def on_log(t: Trainer, point) -> None:
        if bar is not None:
            bar.update(point.iteration - bar.n)
            bar.set_postfix(loss=f"{point.loss:.4f}", psnr=f"{point.psnr:.2f}", gaussians=point.num_gaussians)

    try:
        trainer.train(on_checkpoint=save, on_log=on_log)
    finally:
        if bar is not None:
            bar.close()


def _write_outputs(cfg: DictConfig, dataset, trainer: Trainer, init_source: str, out_dir: Path) -> dict[str, Any]:
    t = time.perf_counter()
    scene = trainer.params.detached_scene()
    map_path = out_dir / "map.ply"
    with replacing(map_path, suffix=".tmp.ply") as tmp:
        write_ply(tmp, scene)
    background = trainer.background
    queries = score_views(scene, trainer.inputs.renderer, dataset.queries, background)
    database = score_views(scene, trainer.inputs.renderer, trainer.inputs.views, background, trainer.inputs.images)
    summary = {
        "map": str(map_path),
        "dataset": dataset.name,
        "root": str(dataset.root),
        "renderer": str(cfg.renderer.name),
        "iterations": trainer.iteration,
        "train_seconds": round(trainer.seconds, 2),
        "train_cpu_seconds": round(trainer.cpu_seconds, 2),
        "num_gaussians": len(scene),
        "sh_degree": scene.sh_degree,
        "densify": str(cfg.fit.densify.strategy),
        "densify_counts": trainer.densify_counts,
        "init": init_source,
        "num_database_views": len(trainer.inputs.views),
        "queries": mean_scores(queries),
        "database": mean_scores(database),
        "per_query": queries,
        "queries_without_pose": sum(v.cam_from_world is None for v in dataset.queries),
    }
    write_json_atomic(out_dir / "fit_curves.json", [vars(p) for p in trainer.curves], indent=0)
    plot_curves(trainer.curves, out_dir / "plots" / "fit_curves.png")
    summary["scoring_seconds"] = round(time.perf_counter() - t, 2)
    write_json_atomic(out_dir / "fit_summary.json", summary, indent=2, default=float)
    q = summary["queries"]
    log.info("fit: %d iterations, %d Gaussians, query PSNR %s dB over %d queries", trainer.iteration, len(scene), q["psnr"], q["count"])
    return summary


__all__ = ["run_fit"]
