"""Geometric re-ranking of retrieval hits by verified RootSIFT matches."""

from __future__ import annotations

import math

import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import look_at
from lsgsfw.plugin import get_registry
from lsgsfw.testing import MockRenderer, tiny_camera
from lsgsfw.types import View
from lsgsfw_plugins.retrieval_anyloc.rerank import rootsift_features, verified_matches


def _view(renderer, camera, x: float, y: float, name: str) -> View:
    pose = look_at(torch.tensor([x, y, 3.0]), torch.tensor([x + 0.2, y + 0.4, 0.0]))
    return View(name, camera, pose, image=renderer.render(None, camera, pose).rgb.float())


def test_same_place_verifies_and_another_place_does_not():
    renderer, camera = MockRenderer(detail=True), tiny_camera(160, 120)
    query = rootsift_features(_view(renderer, camera, 0.0, 0.0, "q").image, 1000)
    near = rootsift_features(_view(renderer, camera, 0.3, 0.1, "near").image, 1000)
    far = rootsift_features(_view(renderer, camera, 7.0, 3.0, "far").image, 1000)
    assert verified_matches(query, near) >= 20
    assert verified_matches(query, far) < 0.25 * verified_matches(query, near)


def test_rerank_orders_the_real_hits_by_verified_matches():
    renderer, camera = MockRenderer(detail=True), tiny_camera(160, 120)
    database = [_view(renderer, camera, x, y, f"db_{i}") for i, (x, y) in enumerate([(20, 20), (0.5, 0.2), (-20, 15), (9, -14), (1.5, 0.4)])]
    entry = get_registry().get("retriever", "anyloc")
    cfg = OmegaConf.merge(OmegaConf.structured(entry.schema), {"db_augmentation": False, "num_clusters": 8, "image_size": 0,
                                                                "cache": False, "top_k": 2, "rerank_candidates": 5})
    retriever = get_registry().create("retriever", cfg)
    retriever.build(database)
    hits = retriever.retrieve(_view(renderer, camera, 0.6, 0.25, "q").image)
    assert [h.view.name for h in hits] == ["db_1", "db_4"]  # the two views of the query's place, nearest first
    inliers = retriever.stats["last_rerank_inliers"]
    assert len(inliers) == 5 and inliers["db_1"] >= inliers["db_4"] > max(inliers[n] for n in ("db_0", "db_2", "db_3"))


def test_the_same_image_verifies_although_the_fundamental_matrix_is_degenerate():
    renderer, camera = MockRenderer(detail=True), tiny_camera(160, 120)
    features = rootsift_features(_view(renderer, camera, 0.0, 0.0, "q").image, 1000)
    assert verified_matches(features, features) >= 0.9 * len(features[0])
