"""Top-k cosine search over unit global descriptors: torch matmul, or faiss when asked and importable."""

from __future__ import annotations

import torch


def _faiss():
    try:
        import faiss  # type: ignore[import-not-found]
    except ImportError:
        return None
    return faiss


class DescriptorIndex:
    """Inner-product (= cosine, descriptors are unit-norm) index of ``[M, G]`` descriptors.

    ``backend``: ``torch`` (a matmul; fine up to ~100k views), ``faiss`` (required), ``auto``
    (faiss when importable, else torch).
    """

    def __init__(self, descriptors: torch.Tensor, backend: str = "torch") -> None:
        if backend not in ("torch", "faiss", "auto"):
            raise ValueError(f"unknown retriever.search_backend {backend!r}; choose torch, faiss or auto")
        self.descriptors = descriptors.float().contiguous()  # [M, G]
        faiss = _faiss() if backend in ("faiss", "auto") else None
        if backend == "faiss" and faiss is None:
            raise ImportError("retriever.search_backend=faiss but faiss is not installed (pip install faiss-cpu)")
        self._faiss_index = None
        if faiss is not None and len(self.descriptors):
            self._faiss_index = faiss.IndexFlatIP(self.descriptors.shape[1])
            self._faiss_index.add(self.descriptors.numpy())

    def __len__(self) -> int:
        return int(self.descriptors.shape[0])

    def search(self, query: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Scores ``[k']`` (descending) and indices ``[k']`` of the best matches, ``k' = min(k, M)``."""
        k = min(int(k), len(self))
        if k <= 0:
            return torch.zeros(0), torch.zeros(0, dtype=torch.long)
        query = query.float().reshape(1, -1)  # [1, G]
        if self._faiss_index is not None:
            scores, indices = self._faiss_index.search(query.numpy(), k)
            return torch.from_numpy(scores[0]), torch.from_numpy(indices[0]).long()
        scores = (self.descriptors @ query[0])  # [M]
        top = torch.topk(scores, k)
        return top.values, top.indices
