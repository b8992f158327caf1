"""Database descriptors are cached on disk and a changed setting or database never reuses them."""

import pytest
import torch

from lsgsfw.testing import MockRenderer, ground_grid_scene
from lsgsfw_plugins.retrieval_anyloc.retriever import AnyLocRetriever

from anyloc_helpers import grid_database, make_cfg


@pytest.fixture
def renderer():
    return MockRenderer()


@pytest.fixture
def database(renderer):
    return grid_database(renderer, nx=3, ny=2)


def build(database, renderer, cache_dir, scene=None, **overrides):
    retriever = AnyLocRetriever(make_cfg(**overrides))
    retriever.build(database, scene=scene if scene is not None else ground_grid_scene(size=6), renderer=renderer, cache_dir=cache_dir)
    return retriever


def test_second_build_reads_the_cache(database, renderer, tmp_path):
    first = build(database, renderer, tmp_path)
    assert first.stats["real_descriptors"] == "computed" and first.stats["rendered_descriptors"] == "computed"
    renders_before = renderer.calls
    second = build(database, renderer, tmp_path)
    assert second.stats == {**first.stats, "vocabulary": "cache", "real_descriptors": "cache", "rendered_descriptors": "cache"}
    assert renderer.calls == renders_before, "a cache hit must not render the augmented views again"
    assert torch.equal(first.indexes["real"].descriptors, second.indexes["real"].descriptors)
    assert torch.equal(first.vocabulary, second.vocabulary)


@pytest.mark.parametrize(
    "override",
    [{"num_clusters": 6}, {"image_size": 128}, {"backbone": {"name": "dense_sift", "stride": 6}},
     {"backbone": {"name": "dense_sift", "bin_sizes": [4]}}, {"seed": 1}, {"aggregation": "gem"}],
    ids=["num_clusters", "image_size", "backbone.stride", "backbone.bin_sizes", "seed", "aggregation"],
)
def test_a_changed_setting_does_not_reuse_the_cache(database, renderer, tmp_path, override):
    build(database, renderer, tmp_path)
    changed = build(database, renderer, tmp_path, **override)
    assert changed.stats["real_descriptors"] == "computed"
    assert changed.stats["rendered_descriptors"] == "computed"
    fresh = build(database, renderer, tmp_path / "fresh", **override)
    assert torch.allclose(changed.indexes["real"].descriptors, fresh.indexes["real"].descriptors)


def test_a_changed_vocabulary_file_does_not_reuse_the_cache(database, renderer, tmp_path):
    vocabulary = tmp_path / "c_centers.pt"
    torch.save(torch.randn(8, 128, generator=torch.Generator().manual_seed(0)), vocabulary)
    build(database, renderer, tmp_path, vocabulary_path=str(vocabulary))
    torch.save(torch.randn(8, 128, generator=torch.Generator().manual_seed(1)), vocabulary)
    assert build(database, renderer, tmp_path, vocabulary_path=str(vocabulary)).stats["real_descriptors"] == "computed"


def test_a_changed_database_does_not_reuse_the_cache(database, renderer, tmp_path):
    build(database, renderer, tmp_path)
    moved = [database[0].__class__(**{**vars(v)}) for v in database]
    moved[1].cam_from_world = moved[1].cam_from_world.clone()
    moved[1].cam_from_world[0, 3] += 0.5  # same names, one pose changed
    assert build(moved, renderer, tmp_path).stats["real_descriptors"] == "computed"
    renamed = [database[0].__class__(**{**vars(v), "name": "x_" + v.name}) for v in database]
    assert build(renamed, renderer, tmp_path).stats["real_descriptors"] == "computed"


def test_a_changed_map_rerenders_but_keeps_real_descriptors(database, renderer, tmp_path):
    build(database, renderer, tmp_path, scene=ground_grid_scene(size=6, seed=0))
    other_map = build(database, renderer, tmp_path, scene=ground_grid_scene(size=6, seed=1))
    assert other_map.stats["real_descriptors"] == "cache"
    assert other_map.stats["rendered_descriptors"] == "computed"


def test_cache_off_writes_nothing(database, renderer, tmp_path):
    retriever = build(database, renderer, tmp_path, cache=False)
    assert retriever.stats["real_descriptors"] == "computed"
    assert not any(tmp_path.rglob("*.pt"))


def test_unreadable_cache_file_is_recomputed(database, renderer, tmp_path):
    build(database, renderer, tmp_path)
    for path in (tmp_path / "anyloc").glob("real-*.pt"):
        path.write_bytes(b"truncated")
    assert build(database, renderer, tmp_path).stats["real_descriptors"] == "computed"
