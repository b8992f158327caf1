"""The Searcher interface: Phase 2b, search of the camera centre given the rotation."""

from __future__ import annotations

from abc import ABC, abstractmethod

from ..types import GaussianScene, SearchProblem, SearchResult
from .renderer import Renderer


class Searcher(ABC):
    """Finds the query's camera centre along the ray through the anchor P (paper Sec. III-C).

    A searcher that estimates the whole pose from the candidate's render alone (structure-based,
    e.g. PnP) sets ``uses_relative_pose = False``: the pipeline then skips the RelPose stage and
    gives every candidate the reference rotation and the anchor at the image centre.

    A searcher that can match the query with the candidate's database photo uses it whenever the
    problem carries one (``SearchProblem.ref_image``). ``uses_reference_photo = True`` asks for it
    on every candidate; ``accepts_reference_photo = True`` lets the pipeline retry with it when no
    candidate gave a result from the renders (``pipeline.retry_search_with_photo``).
    """

    uses_relative_pose: bool = True
    uses_reference_photo: bool = False
    accepts_reference_photo: bool = False

    @abstractmethod
    def search(self, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
        """Best pose for one retrieval candidate; ``SearchResult.loss`` is comparable across candidates."""
