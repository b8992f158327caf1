"""VLAD and GeM against hand computations."""

import math

import torch

from lsgsfw_plugins.retrieval_anyloc.aggregation import assign_to_centers, gem, vlad


def test_vlad_matches_hand_computation():
    # 2 centres on the axes of a 2-D space; three descriptors (normalised inside vlad).
    centers = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    descriptors = torch.tensor([[2.0, 0.0], [3.0, 1.0], [0.0, 5.0]])
    # unit descriptors: (1, 0) -> c0, (0.9487, 0.3162) -> c0, (0, 1) -> c1
    s = 1 / math.sqrt(10)
    c0_sum = torch.tensor([1.0 - 1.0, 0.0]) + torch.tensor([3 * s - 1.0, s])  # residuals to c0 summed
    c1_sum = torch.tensor([0.0, 0.0])  # (0, 1) - c1
    expected = torch.cat([c0_sum / c0_sum.norm(), c1_sum])  # intra-normalised; empty residual stays 0
    expected = expected / expected.norm()
    assert torch.allclose(vlad(descriptors, centers), expected, atol=1e-6)


def test_vlad_intra_normalisation_and_final_norm():
    centers = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    descriptors = torch.tensor([[1.0, 0.2], [1.0, 0.1], [0.3, 1.0]])
    result = vlad(descriptors, centers).reshape(2, 2)
    # both clusters have residuals: each block has the same norm 1/sqrt(2) after intra + final L2
    assert torch.allclose(result.norm(dim=1), torch.full((2,), 1 / math.sqrt(2)), atol=1e-6)


def test_vlad_assignment_is_cosine_not_euclidean():
    centers = torch.tensor([[10.0, 0.0], [0.0, 0.5]])
    descriptors = torch.tensor([[0.6, 0.5]])  # Euclidean-closer to c1, cosine-closer to c0
    assert int(assign_to_centers(descriptors, centers)[0]) == 0


def test_vlad_of_no_descriptors_is_zero():
    result = vlad(torch.zeros(0, 3), torch.eye(3))
    assert result.shape == (9,) and torch.count_nonzero(result) == 0


def test_gem_matches_hand_computation():
    descriptors = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]])
    p = 3.0
    eps = 1e-6
    pooled = torch.tensor([((1 + eps**3 + 0.6**3) / 3) ** (1 / p), ((eps**3 + 1 + 0.8**3) / 3) ** (1 / p)])
    assert torch.allclose(gem(descriptors, p=p), pooled / pooled.norm(), atol=1e-6)
    assert gem(torch.zeros(0, 4)).shape == (4,)
