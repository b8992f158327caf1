"""Database augmentation: midpoint renders, separate ranking of real and rendered hits, the ablation."""

import pytest
import torch

from lsgsfw.geometry import camera_center, pose_midpoint
from lsgsfw.testing import MockRenderer, ground_grid_scene, nadir_pose
from lsgsfw_plugins.retrieval_anyloc.augmentation import midpoint_views
from lsgsfw_plugins.retrieval_anyloc.retriever import AnyLocRetriever

from anyloc_helpers import HEIGHT, grid_database, make_cfg


@pytest.fixture
def renderer():
    return MockRenderer()


@pytest.fixture
def database(renderer):
    return grid_database(renderer, nx=4, ny=2)


def test_midpoints_of_consecutive_views_sorted_by_name(database, renderer):
    shuffled = database[::-1]
    views = midpoint_views(shuffled, ground_grid_scene(size=6), renderer)
    ordered = sorted(database, key=lambda v: v.name)
    assert len(views) == len(database) - 1
    for view, first, second in zip(views, ordered[:-1], ordered[1:]):
        assert view.source == "rendered"
        assert view.metadata["between"] == [first.name, second.name]
        assert torch.allclose(view.cam_from_world, pose_midpoint(first.cam_from_world.double(), second.cam_from_world.double()))
        image = view.load_image()  # rendered lazily by the mock renderer at the first view's camera
        expected = renderer.render(None, first.camera, view.cam_from_world).rgb.float()
        assert torch.allclose(image, expected, atol=1e-4)  # the render uses the map's float32


def test_real_and_rendered_hits_keep_their_own_top_k(database, renderer, tmp_path):
    retriever = AnyLocRetriever(make_cfg(top_k=2, db_augmentation=True))
    retriever.build(database, scene=ground_grid_scene(size=6), renderer=renderer, cache_dir=tmp_path)
    assert retriever.stats["num_rendered"] == len(database) - 1
    query_pose = pose_midpoint(database[2].cam_from_world.double(), database[3].cam_from_world.double())
    hits = retriever.retrieve(renderer.render(None, database[0].camera, query_pose).rgb.float())
    assert [h.source for h in hits] == ["real", "real", "rendered", "rendered"]
    assert [h.rank for h in hits] == [0, 1, 0, 1]
    # the query is exactly the midpoint render between img_1_0 and img_1_1: it is found first
    assert hits[2].view.metadata["between"] == [database[2].name, database[3].name]
    assert hits[2].score == pytest.approx(1.0, abs=1e-5)


def test_ablation_has_no_rendered_views(database, renderer, tmp_path):
    retriever = AnyLocRetriever(make_cfg(top_k=3, db_augmentation=False))
    retriever.build(database, scene=None, renderer=None, cache_dir=tmp_path)
    hits = retriever.retrieve(database[0].image)
    assert [h.source for h in hits] == ["real"] * 3
    assert renderer.calls == len(database)  # only the fixture's renders


def test_augmentation_without_renderer_is_a_clear_error(database):
    retriever = AnyLocRetriever(make_cfg(db_augmentation=True))
    with pytest.raises(ValueError, match="db_augmentation.*renderer"):
        retriever.build(database, scene=None, renderer=None)


def test_augmentation_brings_a_closer_view(database, renderer):
    """A query between two database views: the best rendered hit is closer than the best real one."""
    # global ranking only (the paper's): geometric re-ranking would also bring the real hit closer
    retriever = AnyLocRetriever(make_cfg(top_k=1, db_augmentation=True, rerank_candidates=0))
    retriever.build(database, scene=ground_grid_scene(size=6), renderer=renderer)
    query_pose = nadir_pose(HEIGHT, x=12.0, y=5.0)  # between img_1_0 (y=0) and img_1_1 (y=12), consecutive names
    hits = retriever.retrieve(renderer.render(None, database[0].camera, query_pose).rgb.float())
    distance = {h.source: float((camera_center(h.view.cam_from_world) - camera_center(query_pose)).norm()) for h in hits}
    assert distance["rendered"] < distance["real"]
