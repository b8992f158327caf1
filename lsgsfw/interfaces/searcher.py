"""The Searcher interface: Phase 2b, search of the camera centre given the rotation."""

from __future__ import annotations

from abc import ABC, abstractmethod

from typing import TYPE_CHECKING

import torch

from ..types import Camera, GaussianScene, SearchProblem, SearchResult
from .renderer import Renderer

if TYPE_CHECKING:
    from ..pose_check import PoseCheck


class Searcher(ABC):
    """Finds the query's camera centre along the ray through the anchor P (paper Sec. III-C).

    A searcher that estimates the whole pose from the candidate's render alone (structure-based,
    e.g. PnP) sets ``uses_relative_pose = False``: the pipeline then skips the RelPose stage and
    gives every candidate the reference rotation and the anchor at the image centre.

    A searcher that can match the query with the candidate's database photo uses it whenever the
    problem carries one (``SearchProblem.ref_image``). ``uses_reference_photo = True`` asks for it
    on every candidate; ``accepts_reference_photo = True`` lets the pipeline retry with it when no
    candidate gave a result from the renders (``pipeline.retry_search_with_photo``).

    A searcher whose result rests on correspondences can return them from :meth:`pose_check`; the
    pipeline then checks the refined pose against them (``pipeline.refine_check_chi2``).
    """

    uses_relative_pose: bool = True
    uses_reference_photo: bool = False
    accepts_reference_photo: bool = False

    @abstractmethod
    def search(self, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
        """Best pose for one retrieval candidate; ``SearchResult.loss`` is comparable across candidates."""

    def pose_check(self, query: torch.Tensor, camera: Camera, cam_from_world: torch.Tensor, scene: GaussianScene,
                   renderer: Renderer) -> "PoseCheck | None":
        """The searcher's evidence about the query's pose near ``cam_from_world`` ``[4, 4]`` (its
        Phase-2 result), for checking a later pose (:class:`lsgsfw.pose_check.PoseCheck`); None
        (the default) when it has none."""
        return None
