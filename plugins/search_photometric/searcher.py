"""PhotometricSearcher: the Searcher plugin, dispatching to the paper's or the authors' variant."""

from __future__ import annotations

import time
from typing import Any

import torch

from lsgsfw.plugin.schema import to_schema
from lsgsfw.interfaces import Renderer, Searcher
from lsgsfw.types import GaussianScene, SearchProblem, SearchResult

from .authors_search import authors_search
from .config import PhotometricSearchConfig
from .paper_search import paper_search

VARIANTS = {"paper": paper_search, "authors": authors_search}


class PhotometricSearcher(Searcher):
    """Finds the camera centre on the anchor ray by photometric comparison with the query."""

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = to_schema(PhotometricSearchConfig, cfg)
        if self.cfg.variant not in VARIANTS:
            raise ValueError(f"searcher.variant must be one of {sorted(VARIANTS)}, got {self.cfg.variant!r}")
        if self.cfg.num_steps < 1 or self.cfg.authors_num_candidates < 2:
            raise ValueError("searcher.num_steps must be >= 1 and searcher.authors_num_candidates >= 2")
        if not self.cfg.gamma_max > self.cfg.gamma_min > 0:
            raise ValueError(f"searcher needs 0 < gamma_min < gamma_max, got {self.cfg.gamma_min}, {self.cfg.gamma_max}")

    def search(self, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
        if not problem.anchor_depth > 0 or not torch.isfinite(problem.anchor_world).all():
            raise ValueError(f"search problem has an invalid anchor (depth {problem.anchor_depth}, P {problem.anchor_world.tolist()})")
        start = time.perf_counter()
        result = VARIANTS[self.cfg.variant](self.cfg, problem, scene, renderer)
        if not torch.isfinite(result.cam_from_world).all() or result.loss != result.loss:
            raise RuntimeError(f"{self.cfg.variant} search produced a non-finite pose or loss (renderer output not finite?)")
        result.diagnostics["seconds"] = time.perf_counter() - start
        return result
