"""The main job: localize every query of a dataset and write the run directory.

Run directory (DESIGN.md "Outputs of a run"): ``results.jsonl`` (one line per query, appended as
each query finishes), ``estimated_poses.txt`` (COLMAP images.txt, final phase), ``estimated_model/``
and ``hloc_results.txt`` (:mod:`lsgsfw.io.estimated_model`), ``summary.json``,
``report.md`` with plots, ``run_config.yaml`` (the config the results belong to) and
``database_centers.npy``. Re-running the same command resumes: done queries are skipped; a
different config in the same folder is refused.
"""

from __future__ import annotations

import inspect
import logging
import statistics
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from .config import PipelineConfig
from .config_checks import check_choices, framework_schemas
from .devices import check_renderer_device, pipeline_device
from .errors import ConfigError, UserError
from .geometry import camera_center, center_error, rotation_error_deg
from .io.atomic import write_json_atomic, write_text_atomic
from .io.estimated_model import EstimatedPose, InputModel, write_estimated_model
from .localizer import Localizer, QueryOutcome, StageError, Stages
from .plugin import get_plugin_system
from .runtime import configure_process
from .types import View

log = logging.getLogger("lsgsfw")

#: keys that do not change results: a resumed run may differ in these
NON_RESULT_KEYS = ("progress", "output_dir", "query.limit", "query.retry_failed", "eval", "dataset.unit", "dataset.map_check")
#: the stage kinds of a run's config, in the order they are built
STAGE_KINDS = ("renderer", "retriever", "relpose", "searcher", "refiner")


class RunConfigMismatch(UserError, RuntimeError):
    """The run directory holds results of a different config."""


def result_config(cfg: DictConfig) -> dict[str, Any]:
    """The parts of the config that determine the results (what a resumed run must share)."""
    container = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)
    for dotted in NON_RESULT_KEYS:
        node = container
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node.get(key, {})
        node.pop(leaf, None)
    return container


def claim_run_dir(run_dir: Path, cfg: DictConfig) -> None:
    """Write ``run_config.yaml`` or check that the existing one matches ``cfg``."""
    run_dir.mkdir(parents=True, exist_ok=True)
    config_path = run_dir / "run_config.yaml"
    current = result_config(cfg)
    if config_path.exists():
        previous = OmegaConf.to_container(OmegaConf.load(config_path))
        if previous != current:
            changed = sorted(_diff_keys(previous, current))
            raise RunConfigMismatch(
                f"{run_dir} holds results of a different config (changed: {', '.join(changed[:8])}); "
                f"results are never mixed: use another output folder (hydra.run.dir=...) or delete it"
            )
        return
    write_text_atomic(config_path, OmegaConf.to_yaml(OmegaConf.create(current)))


def _diff_keys(a: Any, b: Any, prefix: str = "") -> set[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        keys = set(a) | set(b)
        return set().union(*(_diff_keys(a.get(k), b.get(k), f"{prefix}{k}.") for k in keys)) if keys else set()
    return set() if a == b else {prefix.rstrip(".")}


def check_query_selection(shard: int, num_shards: int, limit: int | None) -> None:
    """ConfigError unless ``shard`` lies in [0, num_shards) and ``limit`` is None or >= 0 (a negative
    limit would slice the queries from the end)."""
    if num_shards < 1:
        raise ConfigError(f"query.num_shards={num_shards} must be >= 1")
    if not 0 <= shard < num_shards:
        raise ConfigError(f"query.shard={shard} must be in [0, query.num_shards={num_shards})")
    if limit is not None and limit < 0:
        raise ConfigError(f"query.limit={limit} must be >= 0 (null: all queries)")


def select_queries(queries: list[View], shard: int, num_shards: int, names: list[str], limit: int | None) -> list[View]:
    """The queries of this shard (index % num_shards == shard), optionally by name and capped."""
    check_query_selection(shard, num_shards, limit)
    selected = [view for index, view in enumerate(queries) if index % num_shards == shard]
    if names:
        unknown = sorted(set(names) - {view.name for view in queries})
        if unknown:
            raise ConfigError(f"query.names has names that are not queries of the dataset: {unknown[:5]}")
        selected = [view for view in selected if view.name in set(names)]
    return selected[:limit] if limit is not None else selected


def check_config(cfg: DictConfig) -> None:
    """Refuse choice-valued settings outside their choices (ConfigError), before anything is built."""
    registry = get_plugin_system().registry
    schemas = framework_schemas(cfg)
    for kind in STAGE_KINDS:
        if cfg[kind].get("name") in registry.names(kind):
            schemas[kind] = registry.get(kind, cfg[kind].name).schema
    check_choices(cfg, schemas)
    pipeline_device(cfg.pipeline.device)  # pipeline.device=cuda without CUDA: refused now, in one line
    check_query_selection(cfg.query.shard, cfg.query.num_shards, cfg.query.limit)  # before the dataset loads
    if not cfg.pipeline.refine_check_chi2 > 0:
        raise ConfigError(f"pipeline.refine_check_chi2={cfg.pipeline.refine_check_chi2} must be > 0 (inf: no check)")


def build_stages(cfg: DictConfig) -> Stages:
    """Components for the phases that run (``pipeline.phases``), built through the registry.

    A factory that refuses a setting (ValueError) gives a ConfigError naming the component, and
    so does a renderer that does not run on ``pipeline.device``.
    """
    phases = cfg.pipeline.phases
    renderer = _create("renderer", cfg.renderer)
    check_renderer_device(renderer, cfg.renderer.name, pipeline_device(cfg.pipeline.device))
    refiner = _create("refiner", cfg.refiner) if phases >= 3 else None
    refine_photo_count(cfg, refiner, announce=False)  # a refiner that takes none, given some explicitly: refused now
    return Stages(
        renderer=renderer,
        retriever=_create("retriever", cfg.retriever),
        relpose=_create("relpose", cfg.relpose) if phases >= 2 else None,
        searcher=_create("searcher", cfg.searcher) if phases >= 2 else None,
        refiner=refiner,
    )


def _create(kind: str, node: DictConfig):
    try:
        return get_plugin_system().registry.create(kind, node)
    except UserError:
        raise
    except ValueError as error:  # the plugins check their own choices when they are built
        raise ConfigError(_labelled(f"{kind}={node.name}", error)) from error


def open_dataset(cfg: DictConfig):
    """The dataset of ``cfg``; a loader refusing a setting (ValueError) gives a ConfigError naming it."""
    from .data import load_dataset

    try:
        return load_dataset(cfg.dataset)
    except UserError:
        raise
    except ValueError as error:  # e.g. dataset=colmap without dataset.root, a malformed model file
        raise ConfigError(_labelled(f"dataset={cfg.dataset.name}", error)) from error


def load_map(dataset, cfg: DictConfig):
    """The dataset's map as the pipeline renders it: in ``pipeline.map_order``, on ``pipeline.device``
    (the reordered map replaces the file's in the dataset: a large map is not held twice)."""
    from .map_order import map_in_order

    ordered = map_in_order(dataset.load_scene(), cfg.pipeline.map_order)
    dataset.replace_scene(ordered)
    return ordered.to(pipeline_device(cfg.pipeline.device))


def _labelled(label: str, error: Exception) -> str:
    """``label: error``, unless the message names the label already."""
    return str(error) if label in str(error) else f"{label}: {error}"


def done_queries(records: list[dict[str, Any]], retry_failed: bool = True) -> set[str]:
    """Names of the queries a resumed run skips: all recorded ones, or only those that did not fail."""
    return {record["name"] for record in records if not (retry_failed and record.get("status") == "failed")}


def query_record(view: View, outcome: QueryOutcome, error: Exception | None,
                 reprojection_px: dict[int, float | None] | None = None) -> dict[str, Any]:
    """The results.jsonl line of one query (format: :mod:`lsgsfw.eval.records`); ``reprojection_px``
    the phases' reprojection-equivalent errors, when scored."""
    from .eval.records import make_record

    gt = view.cam_from_world
    history = None
    if outcome.refine is not None and gt is not None:
        poses = outcome.refine.pose_history.double()  # [T, 4, 4]
        history = {
            "rotation_error_deg": rotation_error_deg(poses, gt.expand_as(poses)).tolist(),
            "center_error": center_error(poses, gt.expand_as(poses)).tolist(),
        }
    return make_record(
        view.name, outcome.poses, gt,
        status="ok" if error is None else "failed",
        error=None if error is None else f"{type(error).__name__}: {error}" if not isinstance(error, StageError) else str(error),
        failed_stage=getattr(error, "stage", None) if error is not None else None,
        timings=outcome.timings, refine_history=history, metadata=view.metadata, diagnostics=outcome.diagnostics,
        reprojection_px=reprojection_px,
    )


def write_estimated_poses(path: Path, estimated: list[EstimatedPose]) -> None:
    """COLMAP images.txt of the final phase of every localized query (no 2D points), with the ids
    of ``estimated_model/``."""
    lines = ["# Image list with two lines of data per image:", "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
             "#   POINTS2D[] as (X, Y, POINT3D_ID)"]
    for pose in estimated:
        values = " ".join(f"{v:.12g}" for v in [*pose.qvec, *pose.tvec])
        lines += [f"{pose.image_id} {values} {pose.camera_id} {pose.name}", ""]
    write_text_atomic(path, "\n".join(lines) + "\n")


def _progress(iterable, enabled: bool, total: int):
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc="localize", unit="query", dynamic_ncols=True)


def start_process(cfg: DictConfig) -> None:
    """What a process does before it builds anything for ``cfg``: the plugins' configure hook, the
    settings' checks, the seed, torch threads and the allocator (:mod:`lsgsfw.runtime`)."""
    get_plugin_system().manager.hook.lsgsfw_configure(config=cfg)
    check_config(cfg)
    torch.manual_seed(cfg.seed)
    configure_process(cfg.pipeline.num_threads, cfg.pipeline.allocator)


def refine_photo_count(cfg: DictConfig, refiner, announce: bool = True) -> int:
    """The database photos handed to ``refiner`` per query: ``pipeline.refine_photos`` where its
    ``refine()`` takes ``references``; none to one that does not (a refiner written before them),
    unless the setting was changed from its default, which is refused (ConfigError naming both).
    ``announce``: log that the default's photos do not apply (once per run: when the localizer is made)."""
    count = cfg.pipeline.refine_photos
    if refiner is None or count <= 0 or "references" in inspect.signature(refiner.refine).parameters:
        return count
    if count != PipelineConfig.refine_photos:
        raise ConfigError(f"pipeline.refine_photos={count}: refiner={cfg.refiner.name} takes no database "
                          "photos (its refine() has no `references` argument); set pipeline.refine_photos=0")
    if announce:
        log.info("refiner=%s takes no database photos (no `references` argument): pipeline.refine_photos=%d does not apply",
                 cfg.refiner.name, count)
    return 0


def make_localizer(cfg: DictConfig, stages: Stages, scene, database: list | None = None) -> Localizer:
    """The per-query localizer with the ``pipeline`` settings of ``cfg``; ``database`` (views with
    poses) is where ``pipeline.refine_photos`` takes its photos from."""
    pipeline = cfg.pipeline
    return Localizer(stages, scene, phases=pipeline.phases, relpose_min_confidence=pipeline.relpose_min_confidence,
                     min_confidence=pipeline.min_confidence, accept_search_confidence=pipeline.accept_search_confidence,
                     anchor_min_alpha=pipeline.anchor_min_alpha, anchor_radius=pipeline.anchor_radius,
                     retry_search_with_photo=pipeline.retry_search_with_photo, database=list(database or []),
                     refine_photos=refine_photo_count(cfg, stages.refiner), refine_check_chi2=pipeline.refine_check_chi2,
                     refine_check_at=pipeline.refine_check_at)


def run_localization(cfg: DictConfig) -> dict[str, Any]:
    """Localize the queries selected by ``cfg`` and write the run directory; returns the summary."""
    from .data.database_check import readable_database
    from .eval.records import append_record, load_records
    from .eval.report import write_report
    from .eval.reprojection import score_reprojection
    from .eval.summary import summarize

    # settings, stages and dataset are checked before the run directory is claimed: a user error
    # is refused without leaving a run_config.yaml behind
    start_process(cfg)
    stages = build_stages(cfg)
    t0 = time.perf_counter()
    dataset = open_dataset(cfg)
    queries = select_queries(dataset.queries, cfg.query.shard, cfg.query.num_shards, list(cfg.query.names), cfg.query.limit)
    device = pipeline_device(cfg.pipeline.device)
    scene = load_map(dataset, cfg)  # the renderer renders on the map's device
    run_dir = Path(cfg.output_dir)
    results_path = run_dir / "results.jsonl"
    done = done_queries(load_records(results_path), retry_failed=cfg.query.retry_failed)
    todo = [view for view in queries if view.name not in done]
    if todo:  # the retriever reads every database image: a corrupt one is named now, not halfway
        dataset.database = readable_database(dataset.database)
    claim_run_dir(run_dir, cfg)
    log.info("dataset %s: %d database views, %d queries selected, %d already done", dataset.name, len(dataset.database), len(queries), len(done))
    np.save(run_dir / "database_centers.npy", np.array([camera_center(v.cam_from_world).tolist() for v in dataset.database]))
    setup = {"dataset": time.perf_counter() - t0}
    t1 = time.perf_counter()
    if todo:
        stages.retriever.build(dataset.database, scene=scene, renderer=stages.renderer, cache_dir=Path(cfg.cache_dir) / "retrieval")
    setup["retrieval_build"] = time.perf_counter() - t1
    localizer = make_localizer(cfg, stages, scene, dataset.database)

    final_errors: list[float] = []
    bar = _progress(todo, cfg.progress, len(todo))
    for view in bar:
        outcome = QueryOutcome()
        error: Exception | None = None
        try:
            image = view.load_image().to(device)
            localizer.localize(image, view.camera, outcome)
        except StageError as stage_error:
            error = stage_error
        except Exception as unexpected:  # recorded with its reason; the other queries go on
            error = unexpected
            outcome.diagnostics["traceback"] = traceback.format_exc(limit=6)
            log.warning("query %s failed: %s", view.name, unexpected)
        pixels = (score_reprojection(scene, stages.renderer, view.camera, view.cam_from_world, outcome.poses)
                  if cfg.eval.reprojection_error else None)
        record = query_record(view, outcome, error, pixels)
        append_record(results_path, record)
        final = record["phases"].get(str(max(outcome.poses))) if outcome.poses else None
        if final and final["center_error"] is not None:
            final_errors.append(final["center_error"])
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(median_center_err=f"{statistics.median(final_errors):.3g}")

    records = [r for r in load_records(results_path) if r["name"] in {v.name for v in queries}]
    summary = summarize(records, thresholds=[list(t) for t in cfg.eval.thresholds], pass_threshold=tuple(cfg.eval.pass_threshold))
    summary["setup_seconds"] = setup
    summary["objective"] = _objective(summary)
    summary["unit"] = unit = run_unit(cfg.dataset, dataset.metadata)
    write_json_atomic(run_dir / "summary.json", summary, indent=2, default=float)
    estimated = write_estimated_model(run_dir, records, queries, InputModel.read(dataset.metadata.get("model_dir")))
    write_estimated_poses(run_dir / "estimated_poses.txt", estimated)
    split_images = _split_images(records, queries, scene, stages, cfg.eval.num_split_images)
    write_report(run_dir, records, summary, database_centers=np.load(run_dir / "database_centers.npy"), split_images=split_images,
                 unit=unit, database_poses=_database_poses(dataset.database))
    log.info("run directory: %s", run_dir)
    return summary


def _objective(summary: dict[str, Any]) -> float | None:
    """A scalar for sweepers: recall of the final phase at the last (tightest) threshold."""
    final = summary.get("phases", {}).get(str(summary.get("final_phase")))
    if not final or not final.get("recall"):
        return None
    value = final["recall"][-1]["recall"]
    return None if value is None else float(value)


def run_unit(dataset_cfg: DictConfig, metadata: dict[str, Any]) -> str:
    """The length unit of reports: ``dataset.unit``, else the dataset's own (metadata ``unit``), else m."""
    return dataset_cfg.get("unit") or metadata.get("unit") or "m"


def _database_poses(database: list[View]) -> list[tuple[list[float], list[float]]]:
    """(qvec wxyz, tvec) of each database view, for the top view's frustums."""
    from .geometry import pose_to_qvec_tvec

    return [pose_to_qvec_tvec(view.cam_from_world.double()) for view in database]


def worst_first(records: list[dict]) -> list[dict]:
    """Records with a pose, the largest final error first: translation, then rotation error of the
    last phase; records without errors (no ground truth) follow, by name."""
    from .eval.metrics import phase_errors

    def key(record):
        errors = phase_errors(record, max(record["phases"], key=int))
        return (0, -errors[1], -errors[0], record["name"]) if errors else (1, 0.0, 0.0, record["name"])

    return sorted((r for r in records if r.get("phases")), key=key)


def _split_images(records, queries, scene, stages: Stages, count: int):
    """(name, query, render at the final pose) for the ``count`` localized queries of largest final error."""
    by_name = {view.name: view for view in queries}
    out = []
    for record in worst_first(records):
        if len(out) >= count:
            break
        if not record["phases"] or record["name"] not in by_name:
            continue
        view = by_name[record["name"]]
        final = record["phases"][max(record["phases"], key=int)]
        from .geometry import pose_from_qvec_tvec

        pose = pose_from_qvec_tvec(final["qvec"], final["tvec"]).to(scene.dtype)
        with torch.no_grad():
            render = stages.renderer.render(scene, view.camera, pose).rgb.clamp(0, 1)
        out.append((view.name, view.load_image().numpy(), render.float().cpu().numpy()))
    return out
