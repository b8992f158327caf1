"""Global descriptors from dense local ones: hard VLAD (as AnyLoc) and GeM pooling."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def assign_to_centers(descriptors: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
    """Index ``[N]`` of the centre with the highest cosine similarity to each descriptor.

    Args:
        descriptors: ``[N, D]`` local descriptors.
        centers: ``[C, D]`` cluster centres.
    """
    similarity = F.normalize(descriptors, dim=-1) @ F.normalize(centers, dim=-1).T  # [N, C]
    return similarity.argmax(dim=-1)


def vlad(descriptors: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
    """Hard-assignment VLAD ``[C * D]`` of one image, as AnyLoc computes it.

    Descriptors are L2-normalised, assigned to the nearest centre by cosine similarity, their
    residuals to that centre summed per cluster; each cluster's sum is L2-normalised
    (intra-normalisation; empty clusters stay zero), then the flattened vector is L2-normalised.

    Args:
        descriptors: ``[N, D]`` local descriptors (N may be 0: the result is zero).
        centers: ``[C, D]`` vocabulary.
    """
    num_clusters, dim = centers.shape
    if descriptors.ndim != 2 or descriptors.shape[1] != dim:
        raise ValueError(f"descriptors must be [N, {dim}] to match the vocabulary, got {tuple(descriptors.shape)}")
    descriptors = F.normalize(descriptors.to(centers.dtype), dim=-1)  # [N, D]
    assignment = assign_to_centers(descriptors, centers)  # [N]
    residuals = descriptors - centers[assignment]  # [N, D]
    summed = torch.zeros(num_clusters, dim, dtype=centers.dtype, device=centers.device)
    summed.index_add_(0, assignment, residuals)  # [C, D]
    summed = F.normalize(summed, dim=-1)  # intra-normalisation
    return F.normalize(summed.reshape(-1), dim=0)


def gem(descriptors: torch.Tensor, p: float = 3.0, eps: float = 1e-6) -> torch.Tensor:
    """Generalised-mean pooling ``[D]``: ``(mean(max(x, eps)^p))^(1/p)``, then L2-normalised.

    Args:
        descriptors: ``[N, D]`` L2-normalised local descriptors (N may be 0: the result is zero).
    """
    if descriptors.shape[0] == 0:
        return torch.zeros(descriptors.shape[1], dtype=descriptors.dtype, device=descriptors.device)
    pooled = descriptors.clamp(min=eps).pow(p).mean(dim=0).pow(1.0 / p)  # [D]
    return F.normalize(pooled, dim=0)
