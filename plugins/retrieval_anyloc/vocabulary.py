"""VLAD vocabularies: spherical k-means on database descriptors, or AnyLoc's c_centers.pt files."""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F


def kmeans_cosine(
    descriptors: torch.Tensor, num_clusters: int, iterations: int = 50, seed: int = 0
) -> torch.Tensor:
    """K-means with cosine assignment: centres ``[C, D]`` (members' means), deterministic for a seed.

    Descriptors are L2-normalised first. Initialised with k-means++ on the cosine distance; an
    empty cluster is re-seeded with the descriptor worst explained by its centre.

    Args:
        descriptors: ``[N, D]`` with ``N >= num_clusters``.
    """
    num, dim = descriptors.shape
    if num < num_clusters:
        raise ValueError(f"k-means needs at least {num_clusters} descriptors (num_clusters), got {num}")
    x = F.normalize(descriptors.float(), dim=-1)  # [N, D]
    generator = torch.Generator().manual_seed(seed)
    centers = torch.empty(num_clusters, dim)
    centers[0] = x[torch.randint(num, (1,), generator=generator)]
    closest = 1.0 - x @ centers[0]  # [N] cosine distance to the nearest chosen centre
    for c in range(1, num_clusters):
        weights = closest.clamp(min=0)
        if float(weights.sum()) <= 0:  # all points coincide with centres: any point will do
            weights = torch.ones(num)
        centers[c] = x[torch.multinomial(weights, 1, generator=generator)]
        closest = torch.minimum(closest, 1.0 - x @ centers[c])
    assignment = None
    for _ in range(iterations):
        similarity = x @ F.normalize(centers, dim=-1).T  # [N, C]
        best, new_assignment = similarity.max(dim=-1)
        if assignment is not None and torch.equal(new_assignment, assignment):
            break
        assignment = new_assignment
        sums = torch.zeros(num_clusters, dim).index_add_(0, assignment, x)
        counts = torch.bincount(assignment, minlength=num_clusters)
        # Centres are the members' mean (as AnyLoc's k-means): VLAD residuals are taken to them.
        centers = sums / counts.clamp(min=1)[:, None]
        empty = (counts == 0).nonzero().flatten()
        if len(empty):
            centers[empty] = x[best.argsort()[: len(empty)]]
    return centers


def load_vocabulary(path: str | Path, expected_dim: int | None = None) -> torch.Tensor:
    """Cluster centres ``[C, D]`` float32 from a ``.pt`` file (AnyLoc's ``c_centers.pt``).

    Accepts a tensor or a dict holding one under ``c_centers``/``centers``/``centroids``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"VLAD vocabulary file {path} does not exist (retriever.vocabulary_path)")
    obj = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(obj, dict):
        for key in ("c_centers", "centers", "centroids"):
            if key in obj:
                obj = obj[key]
                break
        else:
            raise ValueError(f"{path}: a dict without c_centers/centers/centroids (keys: {sorted(obj)[:10]})")
    if not isinstance(obj, torch.Tensor) or obj.ndim != 2:
        shape = tuple(obj.shape) if isinstance(obj, torch.Tensor) else type(obj).__name__
        raise ValueError(f"{path}: vocabulary must be a tensor [C, D], got {shape}")
    if expected_dim is not None and obj.shape[1] != expected_dim:
        raise ValueError(
            f"{path}: vocabulary has descriptor size {obj.shape[1]}, the backbone produces {expected_dim}"
        )
    return obj.float().contiguous()


def save_vocabulary(path: str | Path, centers: torch.Tensor) -> None:
    """Write centres ``[C, D]`` in AnyLoc's layout (a bare tensor)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    torch.save(centers.detach().cpu().float().contiguous(), path)
