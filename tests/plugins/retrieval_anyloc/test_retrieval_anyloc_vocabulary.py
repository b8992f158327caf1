"""k-means vocabulary: deterministic for a seed, recovers clusters; AnyLoc c_centers.pt files."""

import pytest
import torch

from lsgsfw_plugins.retrieval_anyloc.vocabulary import kmeans_cosine, load_vocabulary, save_vocabulary


def clustered_descriptors(seed: int = 0, per_cluster: int = 50) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    directions = torch.nn.functional.normalize(torch.randn(4, 16, generator=g), dim=-1)  # [4, 16]
    points = directions.repeat_interleave(per_cluster, 0) + 0.05 * torch.randn(4 * per_cluster, 16, generator=g)
    return points, directions


def test_kmeans_is_deterministic_for_a_seed():
    points, _ = clustered_descriptors()
    noisy = torch.cat([points, torch.randn(100, 16, generator=torch.Generator().manual_seed(3))])
    a = kmeans_cosine(noisy, 6, iterations=20, seed=7)
    b = kmeans_cosine(noisy, 6, iterations=20, seed=7)
    c = kmeans_cosine(noisy, 6, iterations=20, seed=8)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)


def test_kmeans_recovers_separated_clusters():
    points, directions = clustered_descriptors()
    centers = kmeans_cosine(points, 4, seed=0)
    similarity = torch.nn.functional.normalize(centers, dim=-1) @ directions.T  # [4, 4]
    assert bool((similarity.max(dim=0).values > 0.99).all()), "every true direction has a centre"


def test_kmeans_needs_enough_descriptors():
    with pytest.raises(ValueError, match="at least 8"):
        kmeans_cosine(torch.randn(5, 3), 8)


def test_vocabulary_file_round_trip(tmp_path):
    centers = torch.randn(32, 128)
    path = tmp_path / "c_centers.pt"
    save_vocabulary(path, centers)
    assert isinstance(torch.load(path, weights_only=True), torch.Tensor)  # AnyLoc's layout: a bare tensor
    assert torch.equal(load_vocabulary(path, expected_dim=128), centers)


def test_vocabulary_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_vocabulary(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    torch.save(torch.randn(32), bad)
    with pytest.raises(ValueError, match="bad.pt.*\\[C, D\\]"):
        load_vocabulary(bad)
    wrong_dim = tmp_path / "wrong_dim.pt"
    torch.save(torch.randn(32, 64), wrong_dim)
    with pytest.raises(ValueError, match="wrong_dim.pt.*64.*128"):
        load_vocabulary(wrong_dim, expected_dim=128)
