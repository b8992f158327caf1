"""retriever.query_rotations: a view flown at the opposite heading is found through the turned query."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import look_at
from lsgsfw.plugin import get_registry
from lsgsfw.testing import MockRenderer, tiny_camera
from lsgsfw.types import View


def _retriever(**overrides):
    entry = get_registry().get("retriever", "anyloc")
    cfg = OmegaConf.merge(OmegaConf.structured(entry.schema), {"db_augmentation": False, "num_clusters": 8, "image_size": 0, "cache": False, **overrides})
    return get_registry().create("retriever", cfg)


def _nadir(x: float, y: float, heading_deg: float) -> torch.Tensor:
    heading = math.radians(heading_deg)
    return look_at(torch.tensor([x, y, 4.0]), torch.tensor([x, y, 0.0]), up=torch.tensor([math.cos(heading), math.sin(heading), 0.0]))


@pytest.fixture(scope="module")
def database():
    renderer = MockRenderer(detail=True)
    camera = tiny_camera(128, 96)
    views = []
    for index, (x, heading) in enumerate([(0.0, 270.0), (3.0, 90.0), (6.0, 90.0), (9.0, 90.0)]):
        pose = _nadir(x, 0.0, heading)
        views.append(View(f"db_{index}", camera, pose, image=renderer.render(None, camera, pose).rgb.float()))
    query = renderer.render(None, camera, _nadir(0.0, 0.0, 90.0)).rgb.float()  # db_0's place, the other heading
    return views, query


def test_the_turned_query_finds_the_view_of_the_opposite_strip(database):
    views, query = database
    turning = _retriever(query_rotations=[0, 180])
    turning.build(views)
    hits = turning.retrieve(query)
    assert hits[0].view.name == "db_0"
    assert hits[0].score > 0.95


def test_without_turns_the_score_of_the_opposite_view_is_lower(database):
    views, query = database
    plain, turning = _retriever(query_rotations=[0]), _retriever(query_rotations=[0, 180])
    plain.build(views)
    turning.build(views)
    score = lambda retriever: next((h.score for h in retriever.search(torch.stack([retriever.describe(query)])) if h.view.name == "db_0"), -1.0)
    turned = {h.view.name: h.score for h in turning.retrieve(query)}["db_0"]
    assert score(plain) < turned - 0.1


def test_bad_rotations_are_refused():
    with pytest.raises(ValueError, match="query_rotations"):
        _retriever(query_rotations=[45])
