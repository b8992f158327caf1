"""The Retriever interface: Phase 1, image retrieval against the reference database."""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import Sequence

import torch

from ..types import GaussianScene, RetrievalHit, View
from .renderer import Renderer


class Retriever(ABC):
    """Ranks database views by global-descriptor similarity to a query image."""

    @abstractmethod
    def build(
        self,
        database: Sequence[View],
        scene: GaussianScene | None = None,
        renderer: Renderer | None = None,
        cache_dir: Path | None = None,
    ) -> None:
        """Index the database (real views with poses).

        A retriever that augments the database renders extra views from ``scene`` with
        ``renderer`` (``View.source == "rendered"``). Descriptors may be cached in ``cache_dir``,
        keyed by every setting that affects them.
        """

    @abstractmethod
    def retrieve(self, query: torch.Tensor) -> list[RetrievalHit]:
        """Candidates for the query image ``[H, W, 3]``, best first within each source.

        With augmentation, real and rendered views are ranked separately and each keeps its own
        top-k, so up to ``2k`` hits are returned.
        """
