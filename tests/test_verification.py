"""The pipeline's own confidence: the map rendered at the pose against the query."""

from __future__ import annotations

import torch

from lsgsfw.geometry import look_at
from lsgsfw.testing import MockRenderer
from lsgsfw.testing.scenes import ground_grid_scene, tiny_camera
from lsgsfw.verification import alignment_score, pose_confidence


def _setup():
    renderer = MockRenderer(detail=True)
    camera = tiny_camera(160, 120)
    pose = look_at(torch.tensor([0.3, -1.5, 3.0]), torch.tensor([0.2, 0.5, 0.0]))
    query = renderer.render(None, camera, pose).rgb.float()
    return renderer, camera, pose, query


def test_alignment_is_one_for_the_same_view_under_another_exposure():
    renderer, camera, pose, query = _setup()
    out = renderer.render(None, camera, pose)
    assert alignment_score((query * 0.6 + 0.15).clamp(0, 1), out.rgb, out.alpha) > 0.99


def test_confidence_separates_the_true_pose_from_another_place():
    renderer, camera, pose, query = _setup()
    scene = ground_grid_scene(size=4)  # ignored by the mock renderer
    elsewhere = look_at(torch.tensor([6.3, 4.5, 3.0]), torch.tensor([6.2, 6.5, 0.0]))
    good = pose_confidence(query, camera, pose, scene, renderer)
    bad = pose_confidence(query, camera, elsewhere, scene, renderer)
    assert good > 0.9
    assert bad < 0.4


def test_nothing_rendered_means_no_confidence():
    renderer, camera, pose, query = _setup()
    out = renderer.render(None, camera, pose)
    assert alignment_score(query, out.rgb, torch.zeros_like(out.alpha)) == 0.0
