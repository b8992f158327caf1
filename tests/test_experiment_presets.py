"""experiment=paper is the paper's method and experiment=authors_code the released code's: composed
with Hydra and checked setting by setting (the sources are named in the preset files)."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from lsgsfw.config import store_framework_configs
from lsgsfw.plugin import get_plugin_system


@pytest.fixture(scope="module", autouse=True)
def hydra_configs():
    store_framework_configs()
    get_plugin_system()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        yield


def composed(*overrides: str):
    return compose("config", overrides=list(overrides))


def test_paper_preset_is_the_paper():
    cfg = composed("experiment=paper")
    # Phase 1 (Sec. IV-A): AnyLoc top-3 over an augmented database, no re-ranking
    assert (cfg.retriever.top_k, cfg.retriever.db_augmentation, cfg.retriever.rerank_candidates) == (3, True, 0)
    # Phase 2 (Sec. III-C, IV-A): the rendered 1D search, Eq. min_search as written
    s = cfg.searcher
    assert s.name == "photometric"
    assert (s.gamma_min, s.gamma_max, s.num_steps, s.alpha, s.beta) == (0.2, 2.0, 30, 0.8, 0.2)
    assert s.normalize is False and s.min_alpha == 0.0  # beta is not muted by min-max normalisation; L_k over every pixel
    assert s.search_long_side == 1600  # released reading, not a quarter of the query
    assert cfg.pipeline.relpose_min_confidence == 0.0  # R_q = dR R_ref always
    # Phase 3 (Sec. III-D, IV-A): Adam lr 0.018, cosine, at most 200 steps, R <- exp([phi]x) R, one level
    r = cfg.refiner
    assert (r.iterations, r.lr, r.cosine_annealing) == (200, 0.018, True)
    assert (r.pose_parameters, r.rotation_pivot, r.translation_scale) == ("increment", "camera", "none")
    assert (r.pyramid_levels, r.refine_scale) == (1, 1.0)
    assert (r.scheduler_t_max, r.patience, r.min_delta) == (300, 50, 0.0)  # released readings of "capped at 200"
    mask = OmegaConf.to_container(r.mask)
    assert mask["name"] == "laplacian" and mask["tau_mode"] == "absolute"  # a predefined threshold, not a quantile
    assert mask["min_alpha"] == 0.0 and mask["standardize"] is False  # Eq. photo_loss on the images as they are


def test_paper_preset_builds_the_paper_components():
    from lsgsfw.pipeline import build_stages
    from lsgsfw_plugins.refine_laplacian.masks import LaplacianPatchMask

    stages = build_stages(composed("experiment=paper"))
    assert type(stages.searcher).__name__ == "PhotometricSearcher"
    assert isinstance(stages.refiner.mask, LaplacianPatchMask) and not stages.refiner.mask.standardize


def test_authors_code_preset_is_the_released_code():
    cfg = composed("experiment=authors_code")
    assert (cfg.retriever.top_k, cfg.retriever.db_augmentation, cfg.retriever.rerank_candidates) == (1, False, 0)
    assert cfg.searcher.name == "authors_reprojection" and cfg.searcher.search_long_side == 1600
    assert cfg.renderer.antialiased is True
    assert cfg.pipeline.relpose_min_confidence == 0.0  # the relative rotation is always applied
    r = cfg.refiner
    assert r.pose_parameters == "absolute"  # so(3) log + camera centre in scene units, not depth-scaled
    assert (r.iterations, r.lr, r.scheduler_t_max) == (200, 0.0018, 300)  # T_max independent of the iterations
    assert (r.early_stopping, r.patience, r.min_delta) == (True, 50, 0.0)
    assert (r.pyramid_levels, r.refine_scale) == (1, 1.0)  # no pyramid, the query's resolution
    assert OmegaConf.to_container(r.mask) == {"name": "authors_variance", "grid": 10, "threshold": 0.02, "drop_ratio": 0.5}


def test_authors_code_preset_builds_the_released_components():
    from lsgsfw.pipeline import build_stages
    from lsgsfw_plugins.refine_laplacian.masks import AuthorsVarianceMask

    stages = build_stages(composed("experiment=authors_code"))
    assert type(stages.searcher).__name__ == "AuthorsReprojectionSearcher"
    assert isinstance(stages.refiner.mask, AuthorsVarianceMask) and not stages.refiner.mask.standardize  # no standardisation


@pytest.mark.parametrize("override", ["refiner.mask=none", "refiner/mask=none"])
def test_mask_none_is_the_full_image_as_rendered(override):
    from lsgsfw.pipeline import build_stages
    from lsgsfw_plugins.refine_laplacian.masks import FullImageMask

    refiner = build_stages(composed(override)).refiner
    assert isinstance(refiner.mask, FullImageMask) and not refiner.mask.standardize
    assert build_stages(composed("experiment=no_mask")).refiner.mask.__class__ is FullImageMask


def test_the_defaults_keep_their_mask():
    """refiner.mask=none changed meaning; the default mask is the Laplacian one (min_alpha 0.9 since the survey dev-set measurement)."""
    cfg = composed()
    assert OmegaConf.to_container(cfg.refiner.mask) == {
        "name": "laplacian", "patch_size": 8, "tau_mode": "quantile", "tau": 0.3, "min_alpha": 0.9, "min_mask_fraction": 0.05,
        "standardize": True}
    assert cfg.refiner.pose_parameters == "increment" and cfg.refiner.scheduler_t_max == 0


def test_moved_keys_name_their_new_place():
    from lsgsfw.errors import user_error_line

    for old, new in (("refiner.tau=0.5", "refiner.mask.tau"), ("refiner.normalize_photometry=false", "refiner.mask.standardize"),
                     ("retriever.sift_stride=6", "retriever.backbone.stride")):
        with pytest.raises(Exception) as info:
            composed(old)
        assert new in user_error_line(info.value), old
