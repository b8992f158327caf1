"""The Searcher interface: Phase 2b, search of the camera centre given the rotation."""

from __future__ import annotations

from abc import ABC, abstractmethod

from ..types import GaussianScene, SearchProblem, SearchResult
from .renderer import Renderer


class Searcher(ABC):
    """Finds the query's camera centre along the ray through the anchor P (paper Sec. III-C)."""

    @abstractmethod
    def search(self, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
        """Best pose for one retrieval candidate; ``SearchResult.loss`` is comparable across candidates."""
